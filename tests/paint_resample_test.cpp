// Equal-volume steps: the volume is conserved, travel and retractions take none, weights and
// colours follow the pieces; visibility defaults and overrides.
#include <gtest/gtest.h>

#include <cmath>

#include "paint/resample.h"
#include "paint/visibility.h"
#include "util/error.h"

namespace fusedep {
namespace {

class XSource : public ColorSource {  // red grows with x
 public:
  std::array<double, 3> At(const std::array<double, 3>& p) const override {
    return {p[0] / 100.0, 0, 0};
  }
  std::array<double, 3> View() const override { return {0, -1, 0}; }
};

TEST(PaintResample, StepsShareTheDepositedVolume) {
  const Toolpath tp = ReadToolpath(
      "M83\n;TYPE:External perimeter\nG1 X10 E1\nG1 E-0.5\nG0 X50\nG1 E0.5\n"
      ";TYPE:Internal infill\nG1 X60 E1\n;TYPE:External perimeter\nG1 X100 E2\n");
  const double area = 2.0;  // mm^2 of filament, a round number for the test
  const PaintSteps s = Resample(tp, area, 1.0, DefaultVisibility(), XSource());
  EXPECT_EQ(s.count, 8);  // (1 + 1 + 2) mm x 2 mm^2 = 8 mm^3
  EXPECT_DOUBLE_EQ(s.cumulative.back(), 8.0);
  // Steps 0-1: external wall; 2-3: infill; 4-7: external wall again.
  for (int t : {0, 1, 4, 5, 6, 7}) EXPECT_FLOAT_EQ(s.weight[t], 1.0f) << t;
  for (int t : {2, 3}) EXPECT_FLOAT_EQ(s.weight[t], 0.0f) << t;
  // Colour at the middle of each step's stretch of bead: x = 2.5, 7.5 (first move), 52.5, ...
  EXPECT_NEAR(s.linear_rgb[0], 0.025, 1e-6);
  EXPECT_NEAR(s.linear_rgb[3], 0.075, 1e-6);
  EXPECT_NEAR(s.linear_rgb[2 * 3], 0.525, 1e-6);
  EXPECT_NEAR(s.linear_rgb[7 * 3], 0.95, 1e-6);
  EXPECT_DOUBLE_EQ(s.box.lo[0], 0);
  EXPECT_DOUBLE_EQ(s.box.hi[0], 100);
}

TEST(PaintResample, APartlySeenStepTakesTheColourOfItsSeenPart) {
  const Toolpath tp =
      ReadToolpath("M83\n;TYPE:Internal infill\nG1 X10 E1\n;TYPE:External perimeter\nG1 X20 E1\n");
  const PaintSteps s = Resample(tp, 1.0, 2.0, DefaultVisibility(), XSource());
  ASSERT_EQ(s.count, 1);
  EXPECT_NEAR(s.weight[0], 0.5, 1e-6);
  EXPECT_NEAR(s.linear_rgb[0], 0.15, 0.001);  // the wall's middle, x = 15
}

TEST(PaintResample, NothingToPaintIsAnError) {
  const Toolpath tp = ReadToolpath("M83\nG0 X10\nG1 E-1\n");
  EXPECT_THROW(Resample(tp, 1.0, 1.0, DefaultVisibility(), XSource()), Error);
}

// One 281-byte move asked for 9.6 million steps (2.3 GB) under the old bound of 50 million: the
// bound (nozzle_units.h's kMaxVolumeSteps) holds after the step and filament conversions.
TEST(PaintResample, StepCountIsBoundedBeforeAnythingIsAllocated) {
  const Toolpath tp = ReadToolpath("M83\nG1 X20 Y20 E2000000\n");
  const double area = 0.25 * 3.141592653589793 * 1.75 * 1.75;  // 2.405 mm^2
  // 2e6 mm x 2.405 mm^2 = 4.81e6 mm^3: 9.62e6 steps of 0.5 mm^3, 481057 of 10 mm^3 (rounded up).
  try {
    Resample(tp, area, 0.5, DefaultVisibility(), XSource());
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("9.62e+06 steps, more than the 4000000"),
              std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("--step-volume"), std::string::npos) << e.what();
  }
  EXPECT_EQ(Resample(tp, area, 10, DefaultVisibility(), XSource()).count, 481057);
}

TEST(PaintVisibility, DefaultsAndOverrides) {
  const Visibility d = DefaultVisibility();
  EXPECT_EQ(d[Feature::kExternalPerimeter], 1);
  EXPECT_EQ(d[Feature::kTopSolid], 1);
  EXPECT_EQ(d[Feature::kBottomSolid], 1);
  EXPECT_EQ(d[Feature::kInfill], 0);
  EXPECT_EQ(d[Feature::kPerimeter], 0);
  EXPECT_EQ(d[Feature::kSupport], 0);
  const Visibility v = ParseVisibility({"infill=0.25", "external_perimeter=2"});
  EXPECT_EQ(v[Feature::kInfill], 0.25);
  EXPECT_EQ(v[Feature::kExternalPerimeter], 2);
  EXPECT_THROW(ParseVisibility({"infil=1"}), Error);
  EXPECT_THROW(ParseVisibility({"infill=-1"}), Error);
  EXPECT_THROW(ParseVisibility({"infill"}), Error);
  EXPECT_THROW(ParseVisibility({"infill=x"}), Error);
}

}  // namespace
}  // namespace fusedep
