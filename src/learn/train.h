// Training a deposition policy with PPO in the simulated printer (the paper's sections IV-V).
// No LibTorch in this interface.
//
// Train(config, run_dir, resume) writes into run_dir:
//   config.json      the full configuration used (every key, defaults included)
//   curve.csv        one row per iteration (iteration 0: the initial policy): iteration,
//                    env_steps, wall_seconds, mean_reward (per step, -DeltaE76 of training
//                    deposits), val_de76 and val_psnr (deterministic policy on the fixed
//                    validation crops; empty where not validated), entropy, approx_kl,
//                    policy_loss, value_loss, clip_fraction, explained_variance, learning_rate,
//                    entropy_coef, epochs (completed before any KL stop)
//   curve.svg        validation DeltaE and mean reward against env steps, with the naive and
//                    shift-rule baselines
//   checkpoint.bin   every checkpoint_every iterations and at the end, written atomically:
//                    networks, optimiser moments, random state, environment state, curve
//   policy.pt        the latest policy (policy.h format), final when training ends
//   best-policy.pt   the policy with the lowest validation DeltaE so far (early stopping)
//   summary.json     baselines and final numbers, and the wall time (never inside a policy
//                    file: a policy's bytes depend only on the configuration and the data)
// With resume, training continues from checkpoint.bin (or, before the first PPO checkpoint, from
// the imitation phase's) and produces the same rows (wall time aside) and byte for byte the same
// policy files as an uninterrupted run, wherever it was interrupted; the configuration must be
// the one the checkpoint was written with.
#pragma once
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "learn/config.h"

namespace fusedep::learn {

struct TrainProgress {
  std::string stage;  // "setup" (with a note), "train", "done"
  std::string note;
  std::int64_t iteration = 0;
  std::int64_t iterations = 0;
  std::int64_t env_steps = 0;
  double seconds = 0;           // wall time of this run so far, resumed time included
  double steps_per_second = 0;  // over the last iteration
  double mean_reward = 0;
  double val_de76 = -1;  // negative: not validated this iteration
  double eta_seconds = 0;
};
using TrainProgressFn = std::function<void(const TrainProgress&)>;

struct TrainOptions {
  // Stop (with a checkpoint) after this many iterations in total, imitation rounds counted first;
  // 0 runs to the end. For interrupting a run deliberately, e.g. in tests of resume.
  std::int64_t stop_after = 0;
  // Without resume, a run folder that already holds a run's files (RunFiles()) is refused, so that
  // a later resume never continues a checkpoint that no longer matches its files; with overwrite
  // those files are deleted first and the run starts over. Other files are left alone.
  bool overwrite = false;
};

// Reads a PPO checkpoint (checkpoint.bin) as far as it can without the run: the container and its
// metadata. Returns its iteration; throws Error naming `origin` for anything malformed.
std::int64_t CheckTrainingCheckpoint(std::string_view bytes, const std::string& origin);

// The same for an imitation checkpoint (imitation-checkpoint.bin; imitate.h): returns its round.
int CheckImitationCheckpoint(std::string_view bytes, const std::string& origin);

// The files and folders a run writes into its run folder.
const std::vector<std::string>& RunFiles();

struct TrainResult {
  std::int64_t iterations = 0;  // PPO iterations completed, in total
  int imitation_rounds = 0;     // imitation rounds completed (imitate.h)
  std::int64_t env_steps = 0;
  double seconds = 0;
  bool finished = false;  // false when stopped early (stop_after)
  // Validation: the final policy, and the baselines on the same crops.
  double val_de76 = 0, val_psnr = 0;
  double naive_de76 = 0, naive_psnr = 0;
  double shift_de76 = 0, shift_psnr = 0;
  double delay_de76 = 0, delay_psnr = 0;
  std::filesystem::path policy;  // run_dir / "policy.pt" when finished
};

// Trains; throws Error for an invalid config, unreadable data, an unusable checkpoint, or a
// resume whose configuration differs from the checkpoint's.
TrainResult Train(const TrainConfig& config, const std::filesystem::path& run_dir, bool resume,
                  const TrainProgressFn& progress = {}, const TrainOptions& options = {});

}  // namespace fusedep::learn
