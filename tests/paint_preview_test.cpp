// The paint preview: what it draws (a bead seen from the front lands where the camera puts it),
// and its bounds: a blob on one spot, a bead as wide as the object and a panel beyond the limit
// each ran for minutes; each now finishes in a child process an alarm would end after 20 s.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <string>

#include "paint/preview.h"
#include "util/error.h"

namespace fusedep {
namespace {

class Plain : public ColorSource {
 public:
  std::array<double, 3> At(const std::array<double, 3>&) const override { return {1, 0, 0}; }
  std::array<double, 3> View() const override { return {0, -1, 0}; }
};

// The preview of a G-code text (every step red in the target, blue in the deposit).
Image Preview(const std::string& gcode, int panel) {
  const Toolpath tp = ReadToolpath(gcode);
  const PaintSteps steps = Resample(tp, 2.0, 0.5, DefaultVisibility(), Plain());
  const auto t = static_cast<std::size_t>(steps.count);
  std::vector<float> red(t * 3, 0.0f), blue(t * 3, 0.0f);
  for (std::size_t i = 0; i < t; ++i) red[i * 3] = blue[i * 3 + 2] = 1.0f;
  return RenderPreview(tp, steps, {{0, -1, 0}}, {&red, &blue}, panel);
}

// A 10 mm bead along x at z 0.2, seen from the front: the panel's middle row, from 5 % to 95 % of
// the width (the camera frames the box at 0.45 of the panel from its centre), is red on the
// left panel and blue on the right.
TEST(PaintPreview, ABeadSeenFromTheFrontLandsAcrossThePanel) {
  const Image img = Preview("M83\n;TYPE:External perimeter\n;WIDTH:0.4\nG1 Z0.2\nG1 X10 E1\n", 100);
  ASSERT_EQ(img.width, 200);
  ASSERT_EQ(img.height, 100);
  auto px = [&](int x, int y, int c) {
    return img.rgb[(static_cast<std::size_t>(y) * 200 + x) * 3 + c];
  };
  for (int x : {6, 50, 93}) {
    EXPECT_EQ(px(x, 50, 0), 255) << x;  // red
    EXPECT_EQ(px(x, 50, 2), 0) << x;
    EXPECT_EQ(px(100 + x, 50, 2), 255) << x;  // blue
  }
  EXPECT_EQ(px(2, 50, 2), 255);  // the white margin
  EXPECT_EQ(px(50, 10, 1), 255);
}

void ExpectFinishes(const std::string& gcode, int panel) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(
      {
        ::alarm(20);
        const Image img = Preview(gcode, panel);
        std::exit(img.width == 2 * panel ? 0 : 3);
      },
      ::testing::ExitedWithCode(0), "")
      << gcode;
}

TEST(PaintPreview, DegenerateObjectsAndWideBeadsAreBounded) {
  // A blob on one spot: the box has no extent, the camera magnified it without end.
  ExpectFinishes("M83\n;TYPE:External perimeter\nG1 Z0.2\nG1 E5\n", 360);
  // A line of 1 um.
  ExpectFinishes("M83\n;TYPE:External perimeter\nG1 Z0.2\nG1 X0.001 E5\n", 360);
  // Beads 100 mm wide (the largest marker accepted) on a 1 mm object, 2000 of them.
  std::string wide = "M83\n;TYPE:External perimeter\n;WIDTH:100\nG1 Z0.2\n";
  for (int k = 0; k < 1000; ++k) wide += "G1 X1 E0.01\nG1 X0 E0.01\n";
  ExpectFinishes(wide, 360);
}

TEST(PaintPreview, PanelSizeIsBounded) {
  const std::string bead = "M83\n;TYPE:External perimeter\nG1 Z0.2\nG1 X10 E1\n";
  EXPECT_THROW(Preview(bead, kMaxPreviewPanel + 1), Error);
  EXPECT_THROW(Preview(bead, kMinPreviewPanel - 1), Error);
  EXPECT_EQ(Preview(bead, kMaxPreviewPanel).width, 2 * kMaxPreviewPanel);
}

}  // namespace
}  // namespace fusedep
