// The imitation warm start (DAgger) of the learned policy: internal to the learn layer.
//
// The expert is the optimal controller asked at each visited state (learn/expert.h). Round r:
//   1. roll out `imitation_crops` fresh training crops, all stepped together; at every step each
//      crop's command is the expert's with probability beta^r (round 0: the expert's own
//      trajectory), otherwise the current policy's deterministic command;
//   2. label every visited state whose command reaches a pixel with the expert's command u* and
//      its curvature Q, and add the samples to the aggregated set (the oldest dropped beyond
//      `imitation_max_samples`);
//   3. fit the actor for `imitation_epochs` passes over the aggregate by Adam on the loss
//      sqrt((u - u*)^T (Q + ridge) (u - u*)), u the command of the actor's mean action: to second
//      order the colour error (DeltaE76) the policy adds over the expert;
//   4. validate on the fixed validation crops and keep the best round (early stopping).
// Labelling states the learner itself visits (DAgger, Ross et al. 2011) is what plain behaviour
// cloning lacks: the policy learns to recover from its own mistakes.
//
// Files in the run folder: imitation.csv (one row per round: round, samples, expert_share,
// rollout_de76, loss, val_de76, val_psnr, wall_seconds), imitation.svg (validation against the
// rounds, with the naive and shift-rule lines), imitation-best-policy.pt,
// imitation-checkpoint.bin (after each round, atomically: actor, optimiser, random state, rows)
// and imitation-data/round-R.bin (each round's samples), so an interrupted phase resumes at
// its last finished round with the same result.
#pragma once
#include <cstdint>
#include <filesystem>
#include <functional>

#include "learn/networks.h"
#include "learn/scoring.h"
#include "learn/train.h"
#include "learn/training.h"

namespace fusedep::learn {

struct ImitationResult {
  int rounds = 0;         // finished, in total
  bool finished = false;  // all rounds done (false: stopped early)
  double seconds = 0;     // wall time of the phase, resumed time included
  Score best;             // the best round's validation (loaded into the actor when finished)
};

// Runs the rounds (or, with `resume`, continues from imitation-checkpoint.bin), stopping after
// `stop_after` rounds in total when positive. When all rounds are done the actor holds the best
// round's parameters. Throws Error for an unusable checkpoint or data file.
ImitationResult Imitate(const TrainingSetup& setup, const std::filesystem::path& run_dir,
                        ActorCritic& model, bool resume, int stop_after,
                        const TrainProgressFn& progress);

}  // namespace fusedep::learn
