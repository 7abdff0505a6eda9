// Colour sources: gradients along Z and a direction, images projected from the six axis
// directions and around a cylinder, colour by tool, and their errors.
#include <gtest/gtest.h>

#include <cmath>

#include "color/color_space.h"
#include "image/image.h"
#include "paint/color_source.h"
#include "support/temp_dir.h"
#include "util/error.h"

namespace fusedep {
namespace {

const Box kBox{{0, 0, 0}, {10, 20, 30}};

// A 4 x 2 image: columns red, green, blue, white; the bottom row black.
std::string Quadrants(const testing::TempDir& dir) {
  Image img;
  img.width = 4;
  img.height = 2;
  img.rgb = {255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  const auto p = (dir / "q.png").string();
  SavePng(p, img);
  return p;
}

// The dominant channel of a linear colour (0 R, 1 G, 2 B), 3 for white, 4 for black.
int Kind(const std::array<double, 3>& c) {
  if (c[0] > 0.9 && c[1] > 0.9 && c[2] > 0.9) return 3;
  if (c[0] < 0.1 && c[1] < 0.1 && c[2] < 0.1) return 4;
  return static_cast<int>(std::max_element(c.begin(), c.end()) - c.begin());
}

TEST(PaintColorSource, GradientAlongZRunsFromBottomToTop) {
  const auto s = MakeColorSource("gradient:z:#ff0000,#0000ff", kBox);
  EXPECT_NEAR(s->At({5, 5, 0})[0], 1.0, 1e-9);
  EXPECT_NEAR(s->At({5, 5, 30})[2], 1.0, 1e-9);
  const auto mid = s->At({0, 0, 15});
  EXPECT_NEAR(mid[0], 0.5, 1e-9);  // linear light
  EXPECT_NEAR(mid[2], 0.5, 1e-9);
  const auto three = MakeColorSource("gradient:z:#ff0000,#00ff00,#0000ff", kBox);
  EXPECT_NEAR(three->At({0, 0, 15})[1], 1.0, 1e-9);
}

TEST(PaintColorSource, GradientAlongADirection) {
  const auto s = MakeColorSource("gradient:1,0,0:#000000,#ffffff", kBox);
  EXPECT_NEAR(s->At({0, 7, 3})[0], 0.0, 1e-9);
  EXPECT_NEAR(s->At({10, 1, 29})[1], 1.0, 1e-9);
  EXPECT_NEAR(s->At({5, 0, 0})[2], 0.5, 1e-9);
}

// A direction's length does not matter, however large or small: 1e200 squared overflowed to
// infinity, every unit component became 0 and the gradient one colour.
TEST(PaintColorSource, GradientDirectionsOfAnyScale) {
  for (const char* dir : {"1,1,0", "1e200,1e200,0", "1e-200,1e-200,0", "3e307,3e307,-0"}) {
    const auto s = MakeColorSource(std::string("gradient:") + dir + ":#ff0000,#0000ff", kBox);
    // Along (1, 1, 0) over the box: from x + y = 0 (red) to x + y = 30 (blue); (5, 10) is half.
    EXPECT_NEAR(s->At({0, 0, 7})[0], 1.0, 1e-9) << dir;
    EXPECT_NEAR(s->At({10, 20, 7})[2], 1.0, 1e-9) << dir;
    EXPECT_NEAR(s->At({5, 10, 0})[0], 0.5, 1e-9) << dir;
  }
}

TEST(PaintColorSource, PlanarProjectionsFromEachSide) {
  testing::TempDir dir;
  const std::string img = Quadrants(dir);
  // Top row of the image is the top of the box seen from the side views; column 0 at the left.
  struct Case {
    std::string view;
    std::array<double, 3> left_top;  // a point that must see column 0 of the top row
  };
  const std::vector<Case> cases = {{"-y", {0.5, 10, 29}},   {"+y", {9.5, 10, 29}},
                                   {"-x", {5, 19.5, 29}},   {"+x", {5, 0.5, 29}},
                                   {"+z", {0.5, 19.5, 15}}, {"-z", {9.5, 19.5, 15}}};
  for (const Case& c : cases) {
    const auto s = MakeColorSource("image:" + img + ":" + c.view, kBox);
    EXPECT_EQ(Kind(s->At(c.left_top)), 0) << c.view;  // red
  }
  const auto front = MakeColorSource("image:" + img, kBox);  // -y by default
  EXPECT_EQ(Kind(front->At({9.5, 0, 29})), 3);               // white, top right
  EXPECT_EQ(Kind(front->At({5, 0, 1})), 4);                  // black, the bottom row
  EXPECT_NEAR(front->View()[1], -1.0, 1e-12);
}

TEST(PaintColorSource, CylinderWrapsAroundTheVerticalAxis) {
  testing::TempDir dir;
  const auto s = MakeColorSource("image:" + Quadrants(dir) + ":cylinder", kBox);
  // The image's middle faces -y and its columns grow counter-clockwise seen from above: the
  // centre of column c (of 4) is at angle (c + 0.5) / 4 turns - half a turn from -y.
  const double r = 8, q = r * std::sqrt(0.5);
  EXPECT_EQ(Kind(s->At({5 - q, 10 + q, 29})), 0);  // column 0, red: back left
  EXPECT_EQ(Kind(s->At({5 - q, 10 - q, 29})), 1);  // column 1, green: front left
  EXPECT_EQ(Kind(s->At({5 + q, 10 - q, 29})), 2);  // column 2, blue: front right
  EXPECT_EQ(Kind(s->At({5 + q, 10 + q, 29})), 3);  // column 3, white: back right
  EXPECT_EQ(Kind(s->At({5 + q, 10 - q, 1})), 4);   // the bottom row
}

TEST(PaintColorSource, ColourByToolTakesEachToolsColour) {
  // Colours given, for tools 0 and 2 of a file that uses 0 and 2; anywhere on the object.
  const ToolContext two{{}, 0b101};
  const auto given = MakeColorSource("tool:#ff0000,,#0000ff", kBox, two);
  EXPECT_NEAR(given->AtTool({1, 2, 3}, 0)[0], 1.0, 1e-12);
  EXPECT_NEAR(given->AtTool({9, 9, 9}, 2)[2], 1.0, 1e-12);
  EXPECT_NEAR(given->AtTool({9, 9, 9}, 2)[0], 0.0, 1e-12);
  // The slicer's colours: #808080 is sRGB 128/255, linear 0.2158605 (IEC 61966-2-1).
  const auto slicer = MakeColorSource("tool", kBox, {{"#808080", "#00ff00"}, 0b11});
  EXPECT_NEAR(slicer->AtTool({0, 0, 0}, 0)[1], 0.2158605, 1e-6);
  EXPECT_NEAR(slicer->AtTool({0, 0, 0}, 1)[1], 1.0, 1e-12);
  // A tool the file uses without a colour is an error naming the tool.
  auto error = [](const std::string& spec, const ToolContext& tools) {
    try {
      MakeColorSource(spec, kBox, tools);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error("tool:#ff0000", {{}, 0b11}).find("no colour for tool T1 (1 given)"),
            std::string::npos);
  EXPECT_NE(error("tool", {{"#ff0000", ""}, 0b11}).find("no colour for tool T1"),
            std::string::npos);
  EXPECT_NE(error("tool", {{}, 0b11}).find("names no tool colours"), std::string::npos);
  EXPECT_NE(error("tool:#ff0000,#12", {{}, 0b11}).find("not a colour"), std::string::npos);
  EXPECT_EQ(error("tool:#ff0000", {{}, 0b01}), "");  // an unused colour may be missing
}

TEST(PaintColorSource, BadSpecsNameTheProblem) {
  auto error = [](const std::string& spec) {
    try {
      MakeColorSource(spec, kBox);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error("gradient:z:#ff0000").find("two colours"), std::string::npos);
  EXPECT_NE(error("gradient:z:#ff00,#000000").find("not a colour"), std::string::npos);
  EXPECT_NE(error("gradient:0,0,0:#ff0000,#000000").find("zero"), std::string::npos);
  EXPECT_NE(error("gradient:1,x,0:#ff0000,#000000").find("three numbers"), std::string::npos);
  EXPECT_NE(error("image:/no/such.png").find("/no/such.png"), std::string::npos);
  EXPECT_NE(error("texture:a.obj").find("unknown colour source"), std::string::npos);
  EXPECT_NE(error("mesh:/no/such.obj").find("/no/such.obj: no such mesh file"), std::string::npos);
}

}  // namespace
}  // namespace fusedep
