#include "cli/common.h"

#include <fmt/format.h>
#include <omp.h>

#include <charconv>

#include "util/error.h"

namespace fusedep::cli {

CLI::Validator PixelSize() {
  return CLI::Validator(
      [](const std::string& value) {
        int v = 0;
        const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
        if (ec != std::errc() || end != value.data() + value.size() || v < 1 || v > kMaxImageSide)
          return fmt::format("{} is not a size in pixels from 1 to the limit of {}", value,
                             kMaxImageSide);
        return std::string();
      },
      "PIXELS");
}

CLI::Validator NonEmptyPath() {
  return CLI::Validator(
      [](const std::string& value) {
        return value.empty() ? std::string("must not be empty (name a file or folder)")
                             : std::string();
      },
      "PATH");
}

void MakeFolder(const std::filesystem::path& dir) {
  std::error_code ignored;
  std::filesystem::create_directories(dir, ignored);
  if (!std::filesystem::is_directory(dir))
    throw Error(fmt::format("{}: cannot create the output folder", dir.string()));
}

void AddCommonOptions(CLI::App* cmd, CommonOptions& o) {
  cmd->add_option("--materials", o.materials,
                  "Materials file (JSON); default: the printer's (its materials key), else " +
                      DefaultMaterialsPath().string());
  cmd->add_option("--cache-dir", o.cache_dir,
                  "Folder for the gamut table cache; default: $FUSEDEP_CACHE_DIR, "
                  "$XDG_CACHE_HOME/fusedep or ~/.cache/fusedep");
  cmd->add_option("--threads", o.threads, "Worker threads (0: all cores)")
      ->check(CLI::Range(0, 1024));
  cmd->add_option("--lut-grid", o.lut_grid, "Gamut table nodes per sRGB axis")
      ->check(CLI::Range(2, 257))
      ->capture_default_str();
}

void AddNozzleOptions(CLI::App* cmd, NozzleParams& nozzle) {
  cmd->add_option("--xi", nozzle.xi,
                  "Nozzle mixing stride xi in (0, 1]: the fraction of the chamber renewed per "
                  "step (paper: 0.6)")
      ->capture_default_str();
  cmd->add_option("--delay", nozzle.delay,
                  "Nozzle delay n in steps between a command and its effect (paper: 5)")
      ->capture_default_str();
  cmd->add_option("--default-mixture", nozzle.default_mixture,
                  "Chamber contents before the print, one fraction per material (default: "
                  "uniform)")
      ->delimiter(',');
}

int ApplyThreads(int threads) {
  const int n = threads > 0 ? threads : omp_get_num_procs();
  omp_set_num_threads(n);
  return n;
}

TerminalReport::TerminalReport() : started_(std::chrono::steady_clock::now()) {}

run::Callbacks TerminalReport::callbacks() {
  run::Callbacks c;
  c.progress = [this](const run::ProgressEvent& e) { Progress(e); };
  c.message = [](const std::string& line) { fmt::print(stderr, "{}\n", line); };
  c.warning = [](const std::string& line) { fmt::print(stderr, "warning: {}\n", line); };
  return c;
}

void TerminalReport::Progress(const run::ProgressEvent& e) {
  auto it = bars_.find(e.task);
  if (e.finished) {
    if (it != bars_.end()) {
      it->second->Finish();
      bars_.erase(it);
    }
    return;
  }
  if (it == bars_.end()) {
    // A bar for a planner only when it takes a while (reported after the first half second).
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
    if (e.task == "plan" && elapsed < 0.5) return;
    it = bars_.emplace(e.task, std::make_unique<ProgressBar>(e.label, e.total, e.unit)).first;
  }
  it->second->Update(e.done, e.note);
}

GamutMap LoadGamut(const Materials& materials, const CommonOptions& options) {
  TerminalReport report;
  return run::LoadGamut(materials, options, report.callbacks());
}

void AddControllerOptions(CLI::App* cmd, ControllerOptions& o) {
  cmd->add_option("--policy", o.policy,
                  "Policy file of the learned controller (default: the "
                  "bundled models/default-policy.pt)");
  cmd->add_flag_function(
      "--no-shield", [&o](std::int64_t) { o.learned.shield = false; },
      "learned controller: the network's plan as it is, without the shield that replaces a "
      "chunk of it by delay's where the model says delay's would be better");
  cmd->add_option("--shield-chunk", o.learned.chunk,
                  "learned controller: steps per decision of the shield")
      ->check(CLI::Range(std::int64_t{1}, kMaxImagePixels))
      ->capture_default_str();
  cmd->add_option("--shield-lookahead", o.learned.lookahead,
                  "learned controller: steps of delay after a chunk by which the shield judges "
                  "both candidates (-1: 2 n + 16)")
      ->check(CLI::Range(std::int64_t{-1}, kMaxImagePixels))
      ->capture_default_str();
  cmd->add_option("--delay-feedback", o.delay.feedback,
                  "delay controller: weight of its closed-loop correction in [0, 1] (0: the "
                  "plain shift by the delay)")
      ->capture_default_str();
  OptimalOptions& opt = o.optimal;
  cmd->add_option("--horizon", opt.horizon,
                  "optimal controller: receding horizon in pixels (15 sees what the learned "
                  "policy sees; 0: the whole path, the full optimum)")
      ->check(CLI::Range(std::int64_t{0}, kMaxImagePixels))
      ->capture_default_str();
  cmd->add_option("--iterations", opt.iterations,
                  "optimal controller: solver iterations at most (per chunk of the path)")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  cmd->add_option("--tolerance", opt.tolerance,
                  "optimal controller: stop when an iteration improves the objective by less "
                  "than this fraction")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option_function<std::string>(
      "--solver",
      [&opt](const std::string& s) {
        if (s == "gauss-newton") {
          opt.solver = OptimalSolver::kGaussNewton;
        } else if (s == "spg") {
          opt.solver = OptimalSolver::kSpg;
        } else {
          throw CLI::ValidationError("--solver", "must be gauss-newton or spg, not " + s);
        }
      },
      "optimal controller: gauss-newton (default) or spg (docs/optimal.md)");
}

}  // namespace fusedep::cli
