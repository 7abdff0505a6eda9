// Training driver for the learned policy until `fusedep train` exists, and for the ablation:
//   bench_learn_train --config FILE -o RUN_DIR [--resume] [--set key=json ...]
//   bench_learn_train --config FILE -o RUN_DIR --ablation [--set key=json ...]
// Progress goes to stdout, one line per iteration. --ablation trains the configuration once per
// activation (relu, siren, paper; same seed and budget) into RUN_DIR/<activation> and draws their
// curves in RUN_DIR/ablation.svg (the paper's figure 6).
#include <fmt/format.h>

#include <cstdio>
#include <exception>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "learn/config.h"
#include "learn/curve.h"
#include "learn/train.h"
#include "util/error.h"
#include "util/files.h"

int main(int argc, char** argv) {
  using namespace fusedep;
  std::string config_file, out;
  bool resume = false, ablation = false;
  std::vector<std::string> sets;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--config" && i + 1 < argc) {
      config_file = argv[++i];
    } else if (a == "-o" && i + 1 < argc) {
      out = argv[++i];
    } else if (a == "--resume") {
      resume = true;
    } else if (a == "--ablation") {
      ablation = true;
    } else if (a == "--set" && i + 1 < argc) {
      sets.push_back(argv[++i]);
    } else {
      std::fprintf(stderr, "usage: %s --config FILE -o RUN_DIR [--resume] [--set key=json]\n",
                   argv[0]);
      return 2;
    }
  }
  if (out.empty()) {
    std::fprintf(stderr, "missing -o RUN_DIR\n");
    return 2;
  }
  try {
    nlohmann::json doc = config_file.empty() ? nlohmann::json::object()
                                             : nlohmann::json::parse(ReadFile(config_file));
    for (const auto& s : sets) {
      const auto eq = s.find('=');
      if (eq == std::string::npos) throw Error("--set needs key=json");
      doc[s.substr(0, eq)] = nlohmann::json::parse(s.substr(eq + 1));
    }
    auto progress = [](const learn::TrainProgress& p) {
      if (p.stage == "setup") {
        fmt::print("setup: {}\n", p.note);
      } else {
        fmt::print(
            "{} {}/{} steps {} {:.0f}s {:.0f} steps/s reward {:.3f}{} eta {:.0f}s\n", p.stage,
            p.iteration, p.iterations, p.env_steps, p.seconds, p.steps_per_second, p.mean_reward,
            p.val_de76 >= 0 ? fmt::format(" val_de76 {:.3f}", p.val_de76) : "", p.eta_seconds);
      }
      std::fflush(stdout);
    };
    if (ablation) {
      learn::CurvePanel reward{
          "Training reward per step (paper, figure 6)", "environment steps", "-DeltaE76", {}};
      learn::CurvePanel val{"Validation mean DeltaE76", "environment steps", "DeltaE76", {}};
      const char* colors[] = {"#2471a3", "#c0392b", "#27ae60"};
      int k = 0;
      for (const char* act : {"relu", "siren", "paper"}) {
        doc["activation"] = act;
        const learn::TrainConfig config = learn::ParseTrainConfig(doc.dump(), config_file);
        const std::filesystem::path dir = std::filesystem::path(out) / act;
        learn::Train(config, dir, resume, progress);
        learn::CurveSeries r{act, colors[k], {}, {}, false}, v{act, colors[k], {}, {}, false};
        std::istringstream csv(ReadFile(dir / "curve.csv"));
        std::string line;
        std::getline(csv, line);  // header
        while (std::getline(csv, line)) {
          std::vector<std::string> cells;
          std::stringstream ls(line);
          for (std::string cell; std::getline(ls, cell, ',');) cells.push_back(cell);
          if (cells.size() < 6) continue;
          const double steps = std::stod(cells[1]);
          if (!cells[3].empty()) r.x.push_back(steps), r.y.push_back(std::stod(cells[3]));
          if (!cells[4].empty()) v.x.push_back(steps), v.y.push_back(std::stod(cells[4]));
        }
        reward.series.push_back(r);
        val.series.push_back(v);
        ++k;
      }
      WriteFileAtomically(std::filesystem::path(out) / "ablation.svg",
                          learn::CurveSvg({reward, val}));
      fmt::print("wrote {}\n", (std::filesystem::path(out) / "ablation.svg").string());
      return 0;
    }
    const learn::TrainConfig config = learn::ParseTrainConfig(doc.dump(), config_file);
    const auto result = learn::Train(config, out, resume, progress);
    fmt::print(
        "final: val de76 {:.3f} psnr {:.2f} | naive {:.3f} / {:.2f} | shift {:.3f} / {:.2f} | "
        "{} iterations, {} steps, {:.0f}s\n",
        result.val_de76, result.val_psnr, result.naive_de76, result.naive_psnr, result.shift_de76,
        result.shift_psnr, result.iterations, result.env_steps, result.seconds);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
