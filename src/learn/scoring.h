// Scores of a policy or a baseline on a fixed set of crops (training validation). No LibTorch.
#pragma once
#include <vector>

#include "color/kubelka_munk.h"
#include "learn/config.h"
#include "learn/data.h"
#include "learn/kernel.h"
#include "print/nozzle.h"

namespace fusedep::learn {

// Mean DeltaE76 over all pixels and mean PSNR over crops (sRGB clamped to [0, 1]; a crop
// printed exactly counts 100 dB).
struct Score {
  double de76 = 0;
  double psnr = 0;
};

// Scores deposited mixtures (one path-ordered array per crop) against the crops' targets.
Score ScoreDeposits(const KubelkaMunk& km, const std::vector<Crop>& crops,
                    const std::vector<std::vector<double>>& deposited);

// Naive (u_t = inverse_t) or, with `shift`, the shift rule (u_t = inverse_{t+n}) on the crops.
Score ScoreBaseline(const KubelkaMunk& km, const NozzleParams& nozzle,
                    const std::vector<Crop>& crops, bool shift);

// The deterministic policy (kernel means; `sigma` non-empty: the mean command) on the crops, all
// stepped together.
Score ScorePolicy(const ActorKernel& kernel, const std::vector<float>& sigma,
                  const ObservationSpec& spec, const KubelkaMunk& km, const NozzleParams& nozzle,
                  const std::vector<Crop>& crops, int threads);

}  // namespace fusedep::learn
