#include "cli/common.h"

#include <fmt/format.h>
#include <omp.h>

#include <charconv>
#include <cmath>

#include "util/error.h"
#include "util/files.h"
#include "util/text.h"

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

namespace {

std::string Bounds(double lo, double hi, bool lo_open, const std::string& unit) {
  const std::string u = unit.empty() ? "" : " (" + unit + ")";
  if (lo_open && lo == 0) return fmt::format("a number > 0 and at most {:g}{}", hi, u);
  return fmt::format("a number from {:g}{} to {:g}{}", lo, lo_open ? " (not included)" : "", hi, u);
}

}  // namespace

CLI::Validator NumberIn(double lo, double hi, const std::string& unit, bool lo_open) {
  const std::string wanted = Bounds(lo, hi, lo_open, unit);
  return CLI::Validator(
      [=](const std::string& value) {
        double v = 0;
        const char* first = value.data() + (!value.empty() && value[0] == '+' ? 1 : 0);
        const auto [end, ec] = std::from_chars(first, value.data() + value.size(), v);
        const bool number = ec == std::errc() && end == value.data() + value.size() &&
                            std::isfinite(v) && first != end;
        if (number && (lo_open ? v > lo : v >= lo) && v <= hi) return std::string();
        return fmt::format("must be {}, not '{}'", wanted, Printable(value));
      },
      "NUMBER");
}

CLI::Validator PositiveNumber(double most, const std::string& unit) {
  return NumberIn(0, most, unit, true);
}

CLI::Validator IntegerIn(std::int64_t lo, std::int64_t hi) {
  return CLI::Validator(
      [=](const std::string& value) {
        std::int64_t v = 0;
        const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
        if (ec == std::errc() && end == value.data() + value.size() && !value.empty() && v >= lo &&
            v <= hi)
          return std::string();
        return fmt::format("must be a whole number from {} to {}, not '{}'", lo, hi,
                           Printable(value));
      },
      "INTEGER");
}

CLI::Validator NonEmptyPath() {
  return CLI::Validator(
      [](const std::string& value) {
        return value.empty() ? std::string("must not be empty (name a file or folder)")
                             : std::string();
      },
      "PATH");
}

void MakeFolder(const std::filesystem::path& dir) { CreateOutputFolder(dir); }

void AddCommonOptions(CLI::App* cmd, CommonOptions& o) {
  cmd->add_option("--materials", o.materials,
                  "Materials file (JSON); default: the printer's (its materials key), else " +
                      DefaultMaterialsPath().string());
  cmd->add_option("--cache-dir", o.cache_dir,
                  "Folder for the gamut table cache; default: $FUSEDEP_CACHE_DIR, "
                  "$XDG_CACHE_HOME/fusedep or ~/.cache/fusedep");
  cmd->add_option("--threads", o.threads, "Worker threads (0: all cores)")
      ->check(IntegerIn(0, kMaxThreads));
  cmd->add_option("--lut-grid", o.lut_grid, "Gamut table nodes per sRGB axis")
      ->check(IntegerIn(2, 257))
      ->capture_default_str();
}

void AddNozzleOptions(CLI::App* cmd, NozzleParams& nozzle) {
  cmd->add_option("--xi", nozzle.xi,
                  "Nozzle mixing stride xi in (0, 1]: the fraction of the chamber renewed per "
                  "step (paper: 0.6)")
      ->capture_default_str()
      ->check(NumberIn(0, 1, "", true));
  cmd->add_option("--delay", nozzle.delay,
                  "Nozzle delay n in steps between a command and its effect (paper: 5)")
      ->capture_default_str()
      ->check(IntegerIn(0, kMaxNozzleDelay));
  cmd->add_option("--default-mixture", nozzle.default_mixture,
                  "Chamber contents before the print, one fraction per material (default: "
                  "uniform)")
      ->delimiter(',')
      ->check(NumberIn(0, 1, ""));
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
      ->check(IntegerIn(1, kMaxImagePixels))
      ->capture_default_str();
  cmd->add_option("--shield-lookahead", o.learned.lookahead,
                  "learned controller: steps of delay after a chunk by which the shield judges "
                  "both candidates (-1: 2 n + 16)")
      ->check(IntegerIn(-1, kMaxImagePixels))
      ->capture_default_str();
  cmd->add_option("--delay-feedback", o.delay.feedback,
                  "delay controller: weight of its closed-loop correction in [0, 1] (0: the "
                  "plain shift by the delay)")
      ->capture_default_str()
      ->check(NumberIn(0, 1, ""));
  OptimalOptions& opt = o.optimal;
  cmd->add_option("--horizon", opt.horizon,
                  "optimal controller: receding horizon in pixels (15 sees what the learned "
                  "policy sees; 0: the whole path, the full optimum)")
      ->check(IntegerIn(0, kMaxImagePixels))
      ->capture_default_str();
  cmd->add_option("--iterations", opt.iterations,
                  "optimal controller: solver iterations at most (per chunk of the path)")
      ->check(IntegerIn(1, 1000000))
      ->capture_default_str();
  cmd->add_option("--tolerance", opt.tolerance,
                  "optimal controller: stop when an iteration improves the objective by less "
                  "than this fraction")
      ->check(NumberIn(0, 1, ""))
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
