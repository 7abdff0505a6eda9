// The learning command `fusedep train` (the "learned" planner registers itself from
// learn/learned_planner.cpp). Built only with the learning layer (FUSEDEP_HAS_LEARN).
#ifdef FUSEDEP_HAS_LEARN
#include <fmt/format.h>

#include "cli/common.h"
#include "cli/progress.h"
#include "learn/train.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep::cli {

namespace {

struct TrainArgs {
  std::string config, output;
  bool resume = false, overwrite = false;
  int threads = 0;
  std::int64_t stop_after = 0;
};

void RunTrain(const TrainArgs& a) {
  learn::TrainConfig config = learn::LoadTrainConfig(
      a.config.empty() ? ProjectFile("configs/default.json") : std::filesystem::path(a.config));
  if (a.threads > 0) config.threads = a.threads;
  ApplyThreads(config.threads);
  std::unique_ptr<ProgressBar> bar;
  std::string stage;
  learn::TrainOptions options;
  options.stop_after = a.stop_after;
  options.overwrite = a.overwrite;
  auto progress = [&](const learn::TrainProgress& p) {
    if (p.stage == "setup") {
      if (!p.note.empty()) fmt::print(stderr, "{}\n", p.note);
      return;
    }
    if (p.stage != stage) {  // imitation rounds, then PPO iterations: one bar each
      if (bar) bar->Finish();
      stage = p.stage;
      bar =
          std::make_unique<ProgressBar>(stage == "imitate" ? "imitate" : "train",
                                        double(p.iterations), stage == "imitate" ? "round" : "it");
    }
    std::string note = stage == "imitate" ? fmt::format("{:.0f} labels/s  rollout DeltaE76 {:.2f}",
                                                        p.steps_per_second, -p.mean_reward)
                                          : fmt::format("{:.0f} steps/s  reward {:.3f}",
                                                        p.steps_per_second, p.mean_reward);
    if (p.val_de76 >= 0) note += fmt::format("  val DeltaE76 {:.2f}", p.val_de76);
    bar->Update(double(p.iteration), note);
  };
  const learn::TrainResult r = learn::Train(config, a.output, a.resume, progress, options);
  if (bar) bar->Finish();
  if (!r.finished) {
    fmt::print(
        "{}: stopped after {} imitation rounds and {} PPO iterations ({} env steps, {:.0f} s); "
        "continue with --resume\n",
        a.output, r.imitation_rounds, r.iterations, r.env_steps, r.seconds);
    return;
  }
  fmt::print(
      "{}: trained {} imitation rounds and {} PPO iterations ({} env steps) in {:.0f} s -> {}\n",
      a.output, r.imitation_rounds, r.iterations, r.env_steps, r.seconds, r.policy.string());
  fmt::print(
      "  validation: policy PSNR {:.2f} dB / DeltaE76 {:.2f}; naive {:.2f} / {:.2f}; "
      "shift rule {:.2f} / {:.2f}; delay {:.2f} / {:.2f}\n",
      r.val_psnr, r.val_de76, r.naive_psnr, r.naive_de76, r.shift_psnr, r.shift_de76, r.delay_psnr,
      r.delay_de76);
}

}  // namespace

void RegisterTrainCommand(CLI::App& app) {
  auto args = std::make_shared<TrainArgs>();
  CLI::App* cmd = app.add_subcommand(
      "train",
      "Train a deposition policy with PPO in the simulated printer (the paper's method), "
      "optionally after an imitation warm start from the optimal controller");
  cmd->add_option("--config", args->config,
                  "Training configuration (JSON; keys in docs/learning.md); default: "
                  "configs/default.json");
  cmd->add_option("-o,--output", args->output,
                  "Run folder: curve.csv, curve.svg, checkpoints, policy.pt")
      ->required()
      ->check(NonEmptyPath());
  cmd->add_flag("--resume", args->resume, "Continue from the run folder's last checkpoint");
  cmd->add_flag("--overwrite", args->overwrite,
                "Delete the run folder's files of an earlier run and start over (without it, "
                "a folder that holds a run is refused unless --resume)")
      ->excludes("--resume");
  cmd->add_option("--threads", args->threads, "Worker threads (overrides the config's)")
      ->check(CLI::Range(0, 1024));
  cmd->add_option(
         "--stop-after", args->stop_after,
         "Stop after this many imitation rounds + PPO iterations (then --resume continues)")
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{1} << 40));
  cmd->callback([args] { RunTrain(*args); });
}

}  // namespace fusedep::cli
#endif  // FUSEDEP_HAS_LEARN
