// Tests for the batched environment: nozzle arithmetic against NozzleForward, observation
// layout, black padding past the end, the predicted chamber, action modes and rewards.
#include <gtest/gtest.h>

#include <cmath>

#include "color/delta_e.h"
#include "color/gamut.h"
#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "learn/data.h"
#include "learn/env.h"
#include "learn/rng.h"
#include "print/nozzle.h"
#include "print/path.h"
#include "util/error.h"

namespace fusedep::learn {
namespace {

struct Fixture {
  Materials materials = LoadMaterials(DefaultMaterialsPath());
  KubelkaMunk km{materials};
  int n = materials.size();
  std::int64_t steps = 40;
  std::vector<float> lab;
  std::vector<double> inverse;
  Fixture() {
    Rng rng(7);
    inverse.resize(steps * n);
    lab.resize(steps * 3);
    for (std::int64_t t = 0; t < steps; ++t) {
      double sum = 0;
      for (int i = 0; i < n; ++i) sum += inverse[t * n + i] = rng.Uniform();
      for (int i = 0; i < n; ++i) inverse[t * n + i] /= sum;
      const auto l = km.Lab(&inverse[t * n]);
      for (int c = 0; c < 3; ++c) lab[t * 3 + c] = static_cast<float>(l[c]);
    }
  }
  Sequence seq() const { return {lab.data(), inverse.data(), steps}; }
};

ObservationSpec Spec(int n, int delay, ActionMode mode) {
  ObservationSpec s;
  s.materials = n;
  s.delay = delay;
  s.window = 6;
  s.window_offset = 2;
  s.nozzle_state = true;
  s.observe_inverse = true;
  s.action = mode;
  return s;
}

TEST(LearnEnv, SoftmaxActionsAndTheDepositMatchNozzleForwardBitForBit) {
  Fixture f;
  NozzleParams nozzle;  // paper: xi 0.6, delay 5
  BatchEnv env(Spec(f.n, 5, ActionMode::kSoftmax), f.km, nozzle, 2);
  env.Start(0, f.seq(), 0, f.steps);
  env.Start(1, f.seq(), 0, f.steps);
  Rng rng(3);
  std::vector<float> actions(2 * f.n);
  std::vector<double> commands(2 * f.n), deposited(2 * f.n);
  std::vector<float> rewards(2);
  Mixtures u(f.steps, f.n), m(f.steps, f.n);
  for (std::int64_t t = 0; t < f.steps; ++t) {
    for (auto& a : actions) a = static_cast<float>(rng.Normal());
    env.Step(actions.data(), commands.data(), deposited.data(), rewards.data());
    double sum = 0;
    for (int i = 0; i < f.n; ++i) {
      EXPECT_GE(commands[i], 0.0);
      sum += commands[i];
    }
    EXPECT_NEAR(sum, 1.0, 1e-12);
    std::copy_n(commands.begin(), f.n, u.row(t).begin());
    std::copy_n(deposited.begin(), f.n, m.row(t).begin());
    // Reward: -DeltaE76 of the deposit against the target.
    const auto lab = f.km.Lab(deposited.data());
    const color::Vec3<double> target = {f.lab[t * 3], f.lab[t * 3 + 1], f.lab[t * 3 + 2]};
    EXPECT_FLOAT_EQ(rewards[0], static_cast<float>(-color::DeltaE76(lab, target)));
  }
  EXPECT_TRUE(env.done(0));
  const Mixtures expected = NozzleForward(nozzle, u);
  EXPECT_EQ(expected.w, m.w);
}

TEST(LearnEnv, ObservationHoldsTheWindowPaddedBlackAndTheNozzleState) {
  Fixture f;
  NozzleParams nozzle;
  nozzle.xi = 0.5;
  nozzle.delay = 2;
  const ObservationSpec spec = Spec(f.n, 2, ActionMode::kResidual);
  BatchEnv env(spec, f.km, nozzle, 1);
  const std::int64_t begin = f.steps - 5;  // the window (offset 2, length 6) runs off the end
  env.Start(0, f.seq(), begin, f.steps);
  const int L = spec.window, C = spec.WindowChannels();
  ASSERT_EQ(env.window_size(), C * L);
  const auto w = env.window(0);
  for (int j = 0; j < L; ++j) {
    const std::int64_t p = begin + 2 + j;
    for (int c = 0; c < 3; ++c)
      EXPECT_EQ(w[c * L + j], p < f.steps ? f.lab[p * 3 + c] / kLabScale : 0.0f) << j;
    for (int i = 0; i < f.n; ++i)
      EXPECT_EQ(w[(3 + i) * L + j],
                p < f.steps ? static_cast<float>(f.inverse[p * f.n + i]) : 0.0f);
  }
  // Extras: chamber, 2 pending commands, predicted chamber after them (all uniform at reset).
  ASSERT_EQ(env.extra_size(), 4 * f.n);
  for (int k = 0; k < 4 * f.n; ++k) EXPECT_FLOAT_EQ(env.extra()[k], 1.0f / f.n);
  // Advance with known commands and check the pending queue and the prediction.
  std::vector<double> u1(f.n, 0.0), u2(f.n, 0.0);
  u1[0] = 1.0;
  u2[1] = 1.0;
  env.Advance(0, u1.data());
  env.Advance(0, u2.data());
  const float* x = env.extra();
  std::vector<double> chamber(f.n, 1.0 / f.n);
  for (int r = 0; r < 2; ++r)  // two defaults mixed in so far
    for (int i = 0; i < f.n; ++i) chamber[i] = 0.5 * chamber[i] + 0.5 * (1.0 / f.n);
  for (int i = 0; i < f.n; ++i) {
    EXPECT_FLOAT_EQ(x[i], static_cast<float>(chamber[i]));
    EXPECT_FLOAT_EQ(x[f.n + i], static_cast<float>(u1[i]));
    EXPECT_FLOAT_EQ(x[2 * f.n + i], static_cast<float>(u2[i]));
    const double predicted = 0.5 * (0.5 * chamber[i] + 0.5 * u1[i]) + 0.5 * u2[i];
    EXPECT_FLOAT_EQ(x[3 * f.n + i], static_cast<float>(predicted));
  }
}

TEST(LearnEnv, ZeroResidualIsTheShiftRule) {
  Fixture f;
  NozzleParams nozzle;
  BatchEnv env(Spec(f.n, 5, ActionMode::kResidual), f.km, nozzle, 1);
  env.Start(0, f.seq(), 0, f.steps);
  std::vector<float> zero(f.n, 0.0f);
  std::vector<double> u(f.n);
  for (std::int64_t t = 0; t < f.steps; ++t) {
    env.Step(zero.data(), u.data(), nullptr, nullptr);
    const std::int64_t p = std::min(t + 5, f.steps - 1);
    for (int i = 0; i < f.n; ++i) EXPECT_NEAR(u[i], f.inverse[p * f.n + i], 1e-15);
  }
}

TEST(LearnEnv, ZeroLogResidualIsTheShiftRuleUpToTheFloor) {
  Fixture f;
  NozzleParams nozzle;
  BatchEnv env(Spec(f.n, 5, ActionMode::kResidualLog), f.km, nozzle, 1);
  env.Start(0, f.seq(), 0, f.steps);
  std::vector<float> zero(f.n, 0.0f);
  std::vector<double> u(f.n);
  for (std::int64_t t = 0; t < f.steps; ++t) {
    env.Step(zero.data(), u.data(), nullptr, nullptr);
    const std::int64_t p = std::min(t + 5, f.steps - 1);
    // softmax(log(w + eps)) = (w + eps) / (1 + N eps).
    for (int i = 0; i < f.n; ++i)
      EXPECT_NEAR(u[i], (f.inverse[p * f.n + i] + kResidualLogEps) / (1 + f.n * kResidualLogEps),
                  1e-14);
  }
}

TEST(LearnEnv, MeanCommandAveragesTheCommandsOfAntitheticSamples) {
  Fixture f;
  NozzleParams nozzle;
  const ObservationSpec spec = Spec(f.n, 5, ActionMode::kResidual);
  BatchEnv plain(spec, f.km, nozzle, 1), mean(spec, f.km, nozzle, 1);
  plain.Start(0, f.seq(), 0, f.steps);
  mean.Start(0, f.seq(), 0, f.steps);
  std::vector<float> sigma(f.n, 1e-7f), zero(f.n, 0.0f);
  mean.SetMeanCommand(sigma);
  std::vector<double> a(f.n), b(f.n);
  // Vanishing spread: the mean command is the command of the mean.
  plain.Step(zero.data(), a.data(), nullptr, nullptr);
  mean.Step(zero.data(), b.data(), nullptr, nullptr);
  for (int i = 0; i < f.n; ++i) EXPECT_NEAR(a[i], b[i], 1e-6);
  // A wide spread on a projected residual: the average moves mass onto absent materials, and
  // stays on the simplex.
  std::fill(sigma.begin(), sigma.end(), 0.5f);
  mean.SetMeanCommand(sigma);
  mean.Step(zero.data(), b.data(), nullptr, nullptr);
  double sum = 0;
  for (int i = 0; i < f.n; ++i) {
    EXPECT_GT(b[i], 0.0);
    sum += b[i];
  }
  EXPECT_NEAR(sum, 1.0, 1e-12);
  EXPECT_THROW(mean.SetMeanCommand(std::vector<float>(f.n + 1, 0.1f)), Error);
}

TEST(LearnEnv, RejectsAMismatchedPrinter) {
  Fixture f;
  NozzleParams nozzle;
  nozzle.delay = 3;
  EXPECT_THROW(BatchEnv(Spec(f.n, 5, ActionMode::kSoftmax), f.km, nozzle, 1), Error);
  EXPECT_THROW(BatchEnv(Spec(f.n + 1, 3, ActionMode::kSoftmax), f.km, nozzle, 1), Error);
}

TEST(LearnData, ProceduralImagesAreDeterministicVariedAndHighFrequency) {
  const Image a = ProceduralImage(42, 64, 48), b = ProceduralImage(42, 64, 48);
  EXPECT_EQ(a.rgb, b.rgb);
  EXPECT_EQ(a.width, 64);
  EXPECT_EQ(a.height, 48);
  int differing = 0;
  double edges = 0;
  for (std::uint64_t s = 0; s < 20; ++s) {
    const Image c = ProceduralImage(s, 64, 64), d = ProceduralImage(s + 100, 64, 64);
    differing += c.rgb != d.rgb;
    // Mean absolute horizontal step: sharp structure gives large neighbour differences.
    for (int y = 0; y < 64; ++y)
      for (int x = 1; x < 64; ++x)
        edges += std::abs(c.rgb[(y * 64 + x) * 3] - c.rgb[(y * 64 + x - 1) * 3]);
  }
  EXPECT_EQ(differing, 20);
  EXPECT_GT(edges / (20.0 * 64 * 63), 4.0);  // far from smooth images (< 1 grey level a step)
}

TEST(LearnData, CropsFollowTheSerpentinePath) {
  TrainingImage img;
  img.name = "ramp";
  img.width = 7;
  img.height = 5;
  for (int p = 0; p < 35; ++p) {
    img.lab.insert(img.lab.end(), {static_cast<float>(p), 0.0f, 0.0f});
    img.srgb.insert(img.srgb.end(), {0.0f, 0.0f, 0.0f});
    img.inverse.insert(img.inverse.end(), {1.0, 0.0});
  }
  Dataset d;
  d.Add(img);
  Crop crop;
  d.CutCrop(0, 2, 1, 4, 3, crop);
  const Path path = Path::Serpentine(4, 3);
  for (std::int64_t s = 0; s < path.steps(); ++s) {
    const int row = path.RowAt(s) + 1, col = path.ColAt(s) + 2;
    EXPECT_EQ(crop.lab[s * 3], static_cast<float>(row * 7 + col));
  }
  EXPECT_THROW(d.CutCrop(0, 4, 0, 4, 3, crop), Error);
}

}  // namespace
}  // namespace fusedep::learn
