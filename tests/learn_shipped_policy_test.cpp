// The shipped policy (models/default-policy.pt) on images where the hand-made delay rule is
// already exact or nearly so: no error floor (its mean DeltaE76 within 0.05 of delay's on a
// smooth image, a gradient beside a flat patch), for nozzles across its range; and its file
// records the range it was trained for.
#include <gtest/gtest.h>

#include <cmath>

#include "color/delta_e.h"
#include "control/controller.h"
#include "learn/policy.h"
#include "print/nozzle.h"
#include "support/small_gamut.h"

namespace fusedep::learn {
namespace {

class ShippedPolicy : public testing::SmallGamutTest {};

// 64 x 48: the left 40 columns a horizontal gradient from a muted teal to a muted orange, the
// right 24 a flat patch of that orange (no edge anywhere: the serpentine turns at the sides).
Image SmoothImage() {
  Image img;
  img.width = 64;
  img.height = 48;
  img.rgb.resize(img.Pixels() * 3);
  const int from[3] = {70, 130, 125}, to[3] = {200, 140, 90};
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x)
      for (int c = 0; c < 3; ++c) {
        const double s = x / 39.0;
        img.rgb[(static_cast<std::size_t>(y) * img.width + x) * 3 + c] = static_cast<std::uint8_t>(
            x < 40 ? std::lround(from[c] + s * (to[c] - from[c])) : to[c]);
      }
  return img;
}

double MeanDeltaE76(const KubelkaMunk& km, const Job& job, const Mixtures& u) {
  const Mixtures m = NozzleForward(job.nozzle, u);
  double sum = 0;
  for (std::size_t t = 0; t < m.rows(); ++t) {
    const auto lab = km.Lab(m.row(t).data());
    sum += color::DeltaE76(
        lab, {job.target_lab[t * 3], job.target_lab[t * 3 + 1], job.target_lab[t * 3 + 2]});
  }
  return sum / static_cast<double>(m.rows());
}

TEST_F(ShippedPolicy, HasNoErrorFloorOnASmoothImage) {
  const Policy policy = LoadPolicy(DefaultPolicyPath());
  const Image image = SmoothImage();
  for (const auto& [xi, delay] : {std::pair{0.6, 5}, {0.3, 2}, {0.9, 8}}) {
    NozzleParams nozzle;
    nozzle.xi = xi;
    nozzle.delay = delay;
    const auto mapped = testing::MapJob(*gamut_, *km_, image, nozzle);
    const Job& job = mapped->job;
    const double learned =
        MeanDeltaE76(*km_, job, policy.Commands(job.target_lab, job.inverse, *km_, nozzle));
    const double rule = MeanDeltaE76(*km_, job, MakeController("delay")->Plan(job));
    EXPECT_LE(learned, rule + 0.05) << "xi " << xi << " n " << delay << ": delay " << rule;
  }
}

TEST_F(ShippedPolicy, RecordsTheNozzleRangeItWasTrainedFor) {
  const Policy policy = LoadPolicy(DefaultPolicyPath());
  const PolicyInfo& info = policy.info();
  ASSERT_TRUE(info.observation.nozzle_inputs);
  EXPECT_LE(info.range.xi_min, 0.3);
  EXPECT_GE(info.range.xi_max, 0.9);
  EXPECT_EQ(info.range.delay_min, 0);
  EXPECT_GE(info.range.delay_max, 10);
}

}  // namespace
}  // namespace fusedep::learn
