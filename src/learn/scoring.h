// Scores of a policy or a baseline on a fixed set of crops (training validation). No LibTorch.
#pragma once
#include <vector>

#include "color/kubelka_munk.h"
#include "learn/config.h"
#include "learn/data.h"
#include "learn/kernel.h"
#include "print/nozzle.h"

namespace fusedep::learn {

// The PSNR that a crop printed exactly counts in a mean over crops: eval's Psnr is +infinity
// there, which would make every mean infinite.
inline constexpr double kExactPsnr = 100.0;

// eval's Psnr (eval/metrics.h) with +infinity replaced by kExactPsnr.
double CappedPsnr(double psnr);

// Mean DeltaE76 over all pixels and mean PSNR over crops (eval's Psnr of the deposit's sRGB
// clamped to [0, 1] against the crop's, capped by CappedPsnr).
struct Score {
  double de76 = 0;
  double psnr = 0;
};

// Scores deposited mixtures (one path-ordered array per crop) against the crops' targets.
Score ScoreDeposits(const KubelkaMunk& km, const std::vector<Crop>& crops,
                    const std::vector<std::vector<double>>& deposited);

// The baselines a policy is scored against.
enum class Baseline {
  kNaive,  // u_t = inverse_t
  kShift,  // the shift rule u_t = inverse_{t+n}: the delay controller with feedback 0
  kDelay,  // the delay controller (feedback 1)
};

// A baseline on the crops, each printed along its serpentine with its own nozzle.
Score ScoreBaseline(const KubelkaMunk& km, const std::vector<Crop>& crops, Baseline baseline);

// The deterministic policy (kernel means; `sigma` non-empty: the mean command) on the crops, all
// stepped together, each with its own nozzle.
Score ScorePolicy(const ActorKernel& kernel, const std::vector<float>& sigma,
                  const ObservationSpec& spec, const KubelkaMunk& km,
                  const std::vector<Crop>& crops, int threads);

}  // namespace fusedep::learn
