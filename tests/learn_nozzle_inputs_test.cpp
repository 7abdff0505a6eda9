// Tests of policies with the nozzle as an input and the delay_residual action: per-slot nozzles
// against NozzleForward, the window aligned to the pixel a command first reaches, the gate closed
// wherever the deadbeat can follow (and the commands then exactly the delay controller's, whatever
// the network's weights), the nozzle range recorded in the file and enforced, and the segmented
// rollout still equal to the sequential one.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <memory>

#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "control/controller.h"
#include "learn/env.h"
#include "learn/kernel.h"
#include "learn/policy.h"
#include "learn/rng.h"
#include "print/nozzle.h"
#include "util/error.h"

namespace fusedep::learn {
namespace {

constexpr int kMaxDelay = 10;

struct Printer {
  Materials materials = LoadMaterials(DefaultMaterialsPath());
  KubelkaMunk km{materials};
  int n = materials.size();
};

// Path-ordered targets: their inverse mixtures and CIELAB colours.
struct Targets {
  std::vector<double> inverse;
  std::vector<float> lab;
  Mixtures mixtures() const {
    Mixtures m(inverse.size() / 5, 5);
    m.w = inverse;
    return m;
  }
  Sequence seq() const {
    return {lab.data(), inverse.data(), static_cast<std::int64_t>(lab.size() / 3)};
  }
};

Targets FromInverse(const Printer& p, std::vector<double> inverse) {
  Targets t;
  t.inverse = std::move(inverse);
  const std::size_t steps = t.inverse.size() / p.n;
  for (std::size_t k = 0; k < steps; ++k) {
    const auto lab = p.km.Lab(&t.inverse[k * p.n]);
    for (int c = 0; c < 3; ++c) t.lab.push_back(static_cast<float>(lab[c]));
  }
  return t;
}

// Random mixtures, a new one every 5 steps: edges the deadbeat cannot follow.
Targets Blocks(const Printer& p, std::int64_t steps, std::uint64_t seed) {
  Rng rng(seed);
  std::vector<double> w(static_cast<std::size_t>(steps) * p.n), m(p.n);
  for (std::int64_t t = 0; t < steps; ++t) {
    if (t % 5 == 0) {
      double sum = 0;
      for (auto& v : m) sum += v = rng.Uniform() * rng.Uniform();
      for (auto& v : m) v /= sum;
    }
    std::copy(m.begin(), m.end(), w.begin() + t * p.n);
  }
  return FromInverse(p, w);
}

// From the nozzle's reset mixture (uniform) a slow ramp to another mixture with every material
// present, then a flat stretch: every deadbeat command stays on the simplex.
Targets Smooth(const Printer& p, std::int64_t ramp, std::int64_t flat) {
  const std::vector<double> a(p.n, 1.0 / p.n), b = {0.35, 0.05, 0.3, 0.1, 0.2};
  std::vector<double> w;
  for (std::int64_t t = 0; t < ramp + flat; ++t) {
    const double s = std::min(1.0, static_cast<double>(t) / static_cast<double>(ramp));
    for (int i = 0; i < p.n; ++i) w.push_back(a[i] + s * (b[i] - a[i]));
  }
  return FromInverse(p, w);
}

ObservationSpec Spec(int n) {
  ObservationSpec s;
  s.materials = n;
  s.delay = kMaxDelay;
  s.window = 12;
  s.window_offset = 0;
  s.nozzle_state = true;
  s.observe_inverse = true;
  s.nozzle_inputs = true;
  s.action = ActionMode::kDelayResidual;
  return s;
}

NozzleParams Nozzle(double xi, int delay) {
  NozzleParams z;
  z.xi = xi;
  z.delay = delay;
  return z;
}

PolicyInfo Info(int n) {
  PolicyInfo info;
  info.observation = Spec(n);
  info.network.channels = {8, 8, 8};
  info.network.hidden = 16;
  info.mean_command = false;
  info.range = {0.3, 0.9, 0, kMaxDelay};
  return info;
}

// Random weights with a large head: a correction far from zero wherever the gate lets it act.
std::vector<TensorData> RandomTensors(const PolicyInfo& info, std::uint64_t seed) {
  Rng rng(seed);
  std::vector<TensorData> out;
  for (const auto& s :
       NetShapes(info.observation, info.network, info.observation.materials, true)) {
    TensorData t{s.name, s.shape, {}};
    std::int64_t count = 1;
    for (auto d : s.shape) count *= d;
    for (std::int64_t k = 0; k < count; ++k) t.values.push_back(static_cast<float>(rng.Normal()));
    out.push_back(std::move(t));
  }
  return out;
}

Mixtures DelayCommands(const Printer& p, const Targets& t, const NozzleParams& nozzle) {
  Job job;
  job.target_lab = t.lab;
  job.inverse = t.mixtures();
  job.weight.assign(t.lab.size() / 3, 1.0f);
  job.km = &p.km;
  job.nozzle = nozzle;
  return MakeController("delay", ControllerOptions{})->Plan(job);
}

TEST(LearnNozzleInputs, EachSlotMixesWithItsOwnNozzleAndSeesFromWhereItsCommandLands) {
  const Printer p;
  const Targets t = Blocks(p, 60, 3);
  const NozzleParams nozzles[] = {Nozzle(0.3, 0), Nozzle(0.6, 5), Nozzle(0.9, kMaxDelay)};
  BatchEnv env(Spec(p.n), p.km, NozzleParams{}, 3);
  for (int e = 0; e < 3; ++e) {
    env.SetNozzle(e, nozzles[e]);
    env.Start(e, t.seq(), 0, 60);
  }
  Rng rng(5);
  std::vector<Mixtures> u(3, Mixtures(60, p.n)), m(3, Mixtures(60, p.n));
  std::vector<float> actions(3 * p.n);
  std::vector<double> commands(3 * p.n), deposited(3 * p.n);
  const int L = Spec(p.n).window, X = env.extra_size();
  ASSERT_EQ(X, 2 * p.n + 3);
  for (std::int64_t step = 0; step < 60; ++step) {
    for (int e = 0; e < 3; ++e) {
      const auto w = env.window(e);
      for (int j = 0; j < L; ++j) {  // the window starts at pixel t + n
        const std::int64_t px = step + nozzles[e].delay + j;
        const float expect = px < 60 ? t.lab[px * 3] / kLabScale : 0.0f;
        EXPECT_EQ(w[j], expect) << "slot " << e << " step " << step << " j " << j;
      }
      const float* x = env.extra() + e * X;
      EXPECT_FLOAT_EQ(x[2 * p.n + 1], static_cast<float>(nozzles[e].xi));
      EXPECT_FLOAT_EQ(x[2 * p.n + 2], static_cast<float>(nozzles[e].delay) / kDelayInputScale);
      EXPECT_EQ(x[2 * p.n], static_cast<float>(env.gate(e)));
    }
    for (auto& a : actions) a = static_cast<float>(rng.Normal());
    env.Step(actions.data(), commands.data(), deposited.data(), nullptr);
    for (int e = 0; e < 3; ++e) {
      std::copy_n(commands.begin() + e * p.n, p.n, u[e].row(step).begin());
      std::copy_n(deposited.begin() + e * p.n, p.n, m[e].row(step).begin());
    }
  }
  for (int e = 0; e < 3; ++e) EXPECT_EQ(NozzleForward(nozzles[e], u[e]).w, m[e].w) << e;
}

TEST(LearnNozzleInputs, ClosedGateGivesExactlyTheDelayControllersCommands) {
  const Printer p;
  const Targets smooth = Smooth(p, 120, 80);
  const PolicyInfo info = Info(p.n);
  for (std::uint64_t seed : {1, 2}) {
    const Policy policy(info, RandomTensors(info, seed));
    for (const NozzleParams& z : {Nozzle(0.3, 2), Nozzle(0.6, 5), Nozzle(0.9, 8)}) {
      // The gate is closed on every step of the smooth sequence...
      BatchEnv env(info.observation, p.km, z, 1);
      env.Start(0, smooth.seq(), 0, 200);
      std::vector<float> zero(p.n, 0.0f);
      while (!env.done(0)) {
        EXPECT_EQ(env.gate(0), 0.0) << "xi " << z.xi << " step " << env.step(0);
        env.Step(zero.data(), nullptr, nullptr, nullptr);
      }
      // ... so the policy, whatever its weights, issues the delay controller's commands (to
      // rounding: the controller starts from the reset mixture as the predicted chamber, the
      // environment mixes the reset mixture into itself n times to get there).
      const Mixtures learned = policy.Commands(smooth.lab, smooth.mixtures(), p.km, z);
      const Mixtures delay = DelayCommands(p, smooth, z);
      ASSERT_EQ(learned.w.size(), delay.w.size());
      for (std::size_t k = 0; k < delay.w.size(); ++k)
        ASSERT_NEAR(learned.w[k], delay.w[k], 1e-12) << "xi " << z.xi << " entry " << k;
    }
  }
}

TEST(LearnNozzleInputs, OpenGateLetsTheCorrectionActAtEdges) {
  const Printer p;
  const Targets blocks = Blocks(p, 400, 11);
  const PolicyInfo info = Info(p.n);
  const Policy policy(info, RandomTensors(info, 4));
  const NozzleParams z = Nozzle(0.6, 5);
  const Mixtures learned = policy.Commands(blocks.lab, blocks.mixtures(), p.km, z);
  const Mixtures delay = DelayCommands(p, blocks, z);
  std::int64_t differ = 0;
  for (std::size_t t = 0; t < learned.rows(); ++t) {
    double sum = 0;
    for (int i = 0; i < p.n; ++i) {
      EXPECT_GE(learned.row(t)[i], 0.0);
      sum += learned.row(t)[i];
      if (std::abs(learned.row(t)[i] - delay.row(t)[i]) > 1e-3) ++differ;
    }
    EXPECT_NEAR(sum, 1.0, 1e-9);
  }
  EXPECT_GT(differ, 100);  // hard edges every 5 steps: the gate opens and the weights matter
}

TEST(LearnNozzleInputs, TheRangeIsKeptInTheFileAndANozzleOutsideItIsRefused) {
  const Printer p;
  const PolicyInfo info = Info(p.n);
  const Policy policy = ParsePolicy(Policy(info, RandomTensors(info, 6)).Serialize(), "test.pt");
  EXPECT_TRUE(policy.info().observation.nozzle_inputs);
  EXPECT_DOUBLE_EQ(policy.info().range.xi_min, 0.3);
  EXPECT_DOUBLE_EQ(policy.info().range.xi_max, 0.9);
  EXPECT_EQ(policy.info().range.delay_min, 0);
  EXPECT_EQ(policy.info().range.delay_max, kMaxDelay);
  for (const NozzleParams& z : {Nozzle(0.3, 0), Nozzle(0.9, kMaxDelay), Nozzle(0.45, 7)})
    EXPECT_NO_THROW(policy.CheckCompatible(p.n, z)) << z.xi << " " << z.delay;
  for (const NozzleParams& z : {Nozzle(0.25, 5), Nozzle(0.95, 5), Nozzle(0.6, kMaxDelay + 1)}) {
    try {
      policy.CheckCompatible(p.n, z);
      ADD_FAILURE() << "accepted xi " << z.xi << " delay " << z.delay;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("xi 0.3-0.9, delay 0-10 steps"), std::string::npos)
          << e.what();
    }
  }
}

TEST(LearnNozzleInputs, SegmentedRolloutEqualsTheSequentialOne) {
  const Printer p;
  const Targets blocks = Blocks(p, 3000, 8);
  const PolicyInfo info = Info(p.n);
  const Policy policy(info, RandomTensors(info, 9));
  const NozzleParams z = Nozzle(0.4, 7);
  PolicyRunOptions one;
  one.segment_steps = 0;
  one.threads = 1;
  const Mixtures reference = policy.Commands(blocks.lab, blocks.mixtures(), p.km, z, one);
  for (std::int64_t segment : {101, 1000}) {
    PolicyRunOptions o;
    o.segment_steps = segment;
    o.warmup = 0;
    o.threads = 2;
    PolicyRunStats stats;
    EXPECT_EQ(policy.Commands(blocks.lab, blocks.mixtures(), p.km, z, o, &stats).w, reference.w);
    EXPECT_GT(stats.rerun_segments, 0);
  }
}

}  // namespace
}  // namespace fusedep::learn
