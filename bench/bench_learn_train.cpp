// Training driver for the learned policy until `fusedep train` exists, and for the ablation:
//   bench_learn_train --config FILE -o RUN_DIR [--resume] [--set key=json ...]
// Progress goes to stdout, one line per iteration.
#include <fmt/format.h>

#include <cstdio>
#include <exception>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "learn/config.h"
#include "learn/train.h"
#include "util/error.h"
#include "util/files.h"

int main(int argc, char** argv) {
  using namespace fusedep;
  std::string config_file, out;
  bool resume = false;
  std::vector<std::string> sets;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--config" && i + 1 < argc) {
      config_file = argv[++i];
    } else if (a == "-o" && i + 1 < argc) {
      out = argv[++i];
    } else if (a == "--resume") {
      resume = true;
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
    const learn::TrainConfig config = learn::ParseTrainConfig(doc.dump(), config_file);
    const auto result = learn::Train(config, out, resume, [](const learn::TrainProgress& p) {
      if (p.stage == "setup") {
        fmt::print("setup: {}\n", p.note);
      } else {
        fmt::print(
            "{} {}/{} steps {} {:.0f}s {:.0f} steps/s reward {:.3f}{} eta {:.0f}s\n", p.stage,
            p.iteration, p.iterations, p.env_steps, p.seconds, p.steps_per_second, p.mean_reward,
            p.val_de76 >= 0 ? fmt::format(" val_de76 {:.3f}", p.val_de76) : "", p.eta_seconds);
      }
      std::fflush(stdout);
    });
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
