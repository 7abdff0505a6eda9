// Validation scores of policies and baselines on fixed crops (scoring.h).
#include "learn/scoring.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include "control/controller.h"
#include "eval/metrics.h"
#include "learn/env.h"
#include "print/simulate.h"

namespace fusedep::learn {

double CappedPsnr(double psnr) { return std::isinf(psnr) ? kExactPsnr : psnr; }

Score ScoreDeposits(const KubelkaMunk& km, const std::vector<Crop>& crops,
                    const std::vector<std::vector<double>>& deposited) {
  Score s;
  double de_sum = 0;
  std::size_t pixels = 0;
  std::vector<float> lab, srgb;
  for (std::size_t c = 0; c < crops.size(); ++c) {
    const std::size_t steps = crops[c].lab.size() / 3;
    lab.resize(steps * 3);
    srgb.resize(steps * 3);
    MixtureColors(km, deposited[c], srgb, lab);
    // DeltaE76 of the deposits' float CIELAB (the simulator's colours) against the targets.
    for (std::size_t t = 0; t < steps; ++t) {
      double d2 = 0;
      for (int k = 0; k < 3; ++k) {
        const double dl = lab[t * 3 + k] - crops[c].lab[t * 3 + k];
        d2 += dl * dl;
      }
      de_sum += std::sqrt(d2);
    }
    pixels += steps;
    for (float& v : srgb) v = std::clamp(v, 0.0f, 1.0f);
    s.psnr += CappedPsnr(Psnr(srgb, crops[c].srgb));
  }
  s.de76 = pixels ? de_sum / static_cast<double>(pixels) : 0;
  s.psnr = crops.empty() ? 0 : s.psnr / static_cast<double>(crops.size());
  return s;
}

// The naive controller, or the delay controller without feedback (exactly the shift rule
// u_t = inverse_{t+n}) or with it, on the crops.
Score ScoreBaseline(const KubelkaMunk& km, const std::vector<Crop>& crops, Baseline baseline) {
  const int n = km.materials();
  ControllerOptions options;
  options.delay.feedback = baseline == Baseline::kDelay ? 1.0 : 0.0;
  const std::unique_ptr<Controller> controller =
      MakeController(baseline == Baseline::kNaive ? "naive" : "delay", options);
  std::vector<std::vector<double>> deposited(crops.size());
  for (std::size_t c = 0; c < crops.size(); ++c) {
    Job job;  // the crop's steps, already in serpentine order, each counting the same
    job.target_lab = crops[c].lab;
    job.weight.assign(crops[c].lab.size() / 3, 1.0f);
    job.inverse = Mixtures(crops[c].inverse.size() / static_cast<std::size_t>(n), n);
    job.inverse.w = crops[c].inverse;
    job.km = &km;
    job.nozzle = crops[c].nozzle;
    const Mixtures u = controller->Plan(job);
    deposited[c].resize(u.w.size());
    NozzleForward<double>(crops[c].nozzle, n, u.w, deposited[c]);
  }
  return ScoreDeposits(km, crops, deposited);
}

// The deterministic policy (kernel means) on the crops, all stepped together.
Score ScorePolicy(const ActorKernel& kernel, const std::vector<float>& sigma,
                  const ObservationSpec& spec, const KubelkaMunk& km,
                  const std::vector<Crop>& crops, int threads) {
  const int n = km.materials();
  const int e_count = static_cast<int>(crops.size());
  if (e_count == 0) return {};
  BatchEnv env(spec, km, crops[0].nozzle, e_count);
  env.SetMeanCommand(sigma);
  std::vector<std::vector<double>> deposited(crops.size());
  for (int e = 0; e < e_count; ++e) {
    const auto steps = static_cast<std::int64_t>(crops[e].lab.size() / 3);
    deposited[e].assign(static_cast<std::size_t>(steps) * n, 0.0);
    env.SetNozzle(e, crops[e].nozzle);
    env.Start(e, {crops[e].lab.data(), crops[e].inverse.data(), steps}, 0, steps);
  }
  std::vector<float> mean(static_cast<std::size_t>(e_count) * n);
  std::vector<double> dep(static_cast<std::size_t>(e_count) * n);
  std::vector<std::int64_t> at(e_count);
  for (;;) {
    bool any = false;
    for (int e = 0; e < e_count; ++e) {
      at[e] = env.step(e);
      any = any || !env.done(e);
    }
    if (!any) break;
    kernel.Forward(env.window(), env.extra(), e_count, mean.data(), threads);
    env.Step(mean.data(), nullptr, dep.data(), nullptr);
    for (int e = 0; e < e_count; ++e)
      if (at[e] < static_cast<std::int64_t>(deposited[e].size() / n))
        std::copy_n(dep.begin() + e * n, n, deposited[e].begin() + at[e] * n);
  }
  return ScoreDeposits(km, crops, deposited);
}

}  // namespace fusedep::learn
