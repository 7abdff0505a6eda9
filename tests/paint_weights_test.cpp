// The paint job's visibility weights reach the planner: on a synthetic slice whose visible walls
// alternate colour layer by layer with hidden infill between them, optimal planned with the
// weights beats optimal planned as if every step counted, and it uses the hidden steps to change
// the mix (their commands are not their own inverse).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "control/controller.h"
#include "paint/nozzle_units.h"
#include "paint/paint.h"
#include "paint/resample.h"
#include "paint/toolpath.h"
#include "paint/visibility.h"
#include "support/small_gamut.h"

namespace fusedep {
namespace {

constexpr int kLayers = 8;
// Infill strokes per layer: about 17 mm^3 of hidden extrusion between walls of 7.2 mm^3, less than
// the 31 mm^3 a full change takes with the shipped nozzle, so the buffer has to be planned.
constexpr int kStrokes = 10;
constexpr double kLayerHeight = 0.2, kWidth = 0.45, kFilamentArea = 2.4052818754;  // 1.75 mm

// Red on even layers, blue on odd ones (by Z).
class AlternatingLayers : public ColorSource {
 public:
  std::array<double, 3> At(const std::array<double, 3>& p) const override {
    const int layer = static_cast<int>(std::lround(p[2] / kLayerHeight)) - 1;
    return layer % 2 == 0 ? std::array<double, 3>{0.8, 0.05, 0.05}
                          : std::array<double, 3>{0.05, 0.1, 0.8};
  }
  std::array<double, 3> View() const override { return {0, -1, 0}; }
};

// PrusaSlicer-style G-code: per layer a 20 mm square external perimeter, then a zigzag of
// infill inside it (hidden), relative E.
std::string SyntheticSlice() {
  const double e_per_mm = kWidth * kLayerHeight / kFilamentArea;
  std::string g = "M83\nG1 F1800\n";
  char line[128];
  for (int l = 0; l < kLayers; ++l) {
    const double z = kLayerHeight * (l + 1);
    std::snprintf(line, sizeof line, ";LAYER_CHANGE\n;Z:%.1f\n;HEIGHT:0.2\nG1 Z%.1f\n", z, z);
    g += line;
    g += ";TYPE:External perimeter\n;WIDTH:0.45\nG0 X0 Y0\n";
    const double square[4][2] = {{20, 0}, {20, 20}, {0, 20}, {0, 0}};
    for (const auto& c : square) {
      std::snprintf(line, sizeof line, "G1 X%.3f Y%.3f E%.5f\n", c[0], c[1], 20 * e_per_mm);
      g += line;
    }
    g += ";TYPE:Internal infill\nG0 X1 Y1\n";
    for (int k = 0; k < kStrokes; ++k) {  // strokes of 18 mm, 0.45 mm apart
      const double y = 1 + 0.45 * k, x = k % 2 == 0 ? 19 : 1;
      std::snprintf(line, sizeof line, "G1 X%.3f Y%.3f E%.5f\nG1 Y%.3f E%.5f\n", x, y,
                    18 * e_per_mm, y + 0.45, 0.45 * e_per_mm);
      g += line;
    }
  }
  return g;
}

class PaintWeights : public testing::SmallGamutTest {};

TEST_F(PaintWeights, OptimalUsesHiddenInfillAsATransitionBuffer) {
  const Toolpath path = ReadToolpath(SyntheticSlice());
  VolumeNozzle nozzle;  // the shipped guess: V_mix 5, V_dead 8 mm^3
  nozzle.mixing_volume = 5;
  nozzle.dead_volume = 8;
  const double dv = StepVolume(nozzle, 1.0);
  const PaintSteps steps =
      Resample(path, kFilamentArea, dv, DefaultVisibility(), AlternatingLayers());
  const auto t_count = static_cast<std::size_t>(steps.count);
  // The targets through the gamut map, as the pipeline does.
  Image img;
  img.width = static_cast<int>(t_count);
  img.height = 1;
  img.rgb.resize(t_count * 3);
  for (std::size_t i = 0; i < t_count * 3; ++i)
    img.rgb[i] = static_cast<std::uint8_t>(
        std::lround(std::pow(double(steps.linear_rgb[i]), 1 / 2.2) * 255));  // any sRGB will do
  GamutMapped mapped = gamut_->Map(img);
  const NozzleParams step_nozzle = StepNozzle(nozzle, dv);
  const Job weighted = MakePaintJob(steps, mapped.lab, mapped.mixtures, *km_, step_nozzle);
  Job uniform = weighted;
  std::fill(uniform.weight.begin(), uniform.weight.end(), 1.0f);

  std::size_t hidden = 0;
  for (float w : steps.weight) hidden += w == 0;
  ASSERT_GT(hidden, t_count / 2);  // the infill is most of the volume
  ASSERT_LT(hidden, t_count);

  ControllerOptions options;
  auto optimal = MakeController("optimal", options);
  const int layers = kLayers;
  const PaintScore with_weights =
      ScorePlan(weighted, steps, optimal->Plan(weighted), "optimal", layers);
  const PaintScore every_step =
      ScorePlan(weighted, steps, optimal->Plan(uniform), "optimal", layers);
  auto delay = MakeController("delay", options);
  const PaintScore delay_score = ScorePlan(weighted, steps, delay->Plan(weighted), "delay", layers);
  std::printf(
      "visible CIEDE76 mean: optimal weighted %.3f, optimal every weight 1 %.3f, delay %.3f\n",
      with_weights.de76_mean, every_step.de76_mean, delay_score.de76_mean);
  std::printf("visible CIEDE76 p95: optimal weighted %.3f, optimal every weight 1 %.3f\n",
              with_weights.de76_p95, every_step.de76_p95);
  // Lower by a clear margin (measured: 14.7 against 25.4; the first wall, printed before any
  // command reaches the chamber, is the same in both).
  EXPECT_LT(with_weights.de76_mean, 0.8 * every_step.de76_mean);
  EXPECT_LT(with_weights.de76_mean, delay_score.de76_mean);

  // On the hidden steps the weighted plan is far from each step's own inverse: it is preparing
  // the next wall's colour, not printing the infill's.
  const auto n = static_cast<std::size_t>(km_->materials());
  auto hidden_distance = [&](const Mixtures& u) {
    double sum = 0;
    for (std::size_t t = 0; t < t_count; ++t) {
      if (steps.weight[t] != 0) continue;
      for (std::size_t i = 0; i < n; ++i)
        sum += std::abs(u.w[t * n + i] - weighted.inverse.w[t * n + i]);
    }
    return sum / double(hidden);
  };
  const double d_weighted = hidden_distance(with_weights.commands);
  const double d_uniform = hidden_distance(every_step.commands);
  std::printf(
      "hidden steps, mean L1 distance of the command from the inverse: weighted %.3f, "
      "every weight 1 %.3f\n",
      d_weighted, d_uniform);
  EXPECT_GT(d_weighted, 0.2);
}

}  // namespace
}  // namespace fusedep
