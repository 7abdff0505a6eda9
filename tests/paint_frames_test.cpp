// The object's frame: primes, intro lines, skirt, supports, raft and wipe tower are not the object;
// each labelled object of a plate is its own frame; --color NAME=SOURCE picks a frame.
#include <gtest/gtest.h>

#include <string>

#include "paint/frames.h"
#include "util/error.h"

namespace fusedep {
namespace {

// Expects the box lo..hi in x, y and z, to 1e-9 mm.
void ExpectBox(const Box& b, std::array<double, 3> lo, std::array<double, 3> hi) {
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(b.lo[i], lo[i], 1e-9) << "lo " << i;
    EXPECT_NEAR(b.hi[i], hi[i], 1e-9) << "hi " << i;
  }
}

// A 10 x 10 mm square wall at z 0.2 from (20, 20), one layer, after `before` and with `after`.
std::string Square(const std::string& before, const std::string& after) {
  return before +
         ";LAYER:0\n;TYPE:WALL-OUTER\nG0 X20 Y20 Z0.2\nG1 X30 Y20 E1\nG1 X30 Y30 E2\n"
         "G1 X20 Y30 E3\nG1 X20 Y20 E4\n" +
         after;
}

TEST(PaintFrames, CurasStockPrimeAtHomeIsNotTheObject) {
  // Cura's stock start code: home, lift 15 mm, prime 3 mm of filament where the head is.
  const std::string cura_start =
      "M82\nG28 ;Home\nG1 Z15.0 F6000 ;Move the platform down 15mm\n;Prime the extruder\n"
      "G92 E0\nG1 F200 E3\nG92 E0\n";
  const ObjectFrames f = FindObjectFrames(ReadToolpath(Square(cura_start, "")));
  ASSERT_EQ(f.frames.size(), 1u);
  ExpectBox(f.frames[0].box, {20, 20, 0.2}, {30, 30, 0.2});
  EXPECT_TRUE(f.warnings.empty());
  // The prime deposits (it is hidden extrusion), but is not the object's: its position was never
  // set (after G28), it comes before the first layer and it has no feature.
  const Toolpath tp = ReadToolpath(Square(cura_start, ""));
  EXPECT_GT(tp.moves[1].deposit, 0);
  EXPECT_FALSE(tp.moves[1].xy_known);
  EXPECT_FALSE(IsObjectExtrusion(tp.moves[1]));
}

TEST(PaintFrames, IntroLineSkirtSupportRaftAndWipeTowerAreNotTheObject) {
  const std::string prusa_start =  // PrusaSlicer-style: custom start code with an intro line
      "M83\n;TYPE:Custom\nG28 W\nG1 Y-3 F1000\nG1 Z0.2\nG1 X60 E9 F1000 ; intro line\n";
  const std::string rest =
      ";TYPE:SKIRT\nG1 X5 Y5 E1\n;TYPE:SUPPORT\nG1 X0 Y0 E1\n;TYPE:SUPPORT-INTERFACE\n"
      "G1 X50 Y50 E1\n;TYPE:PRIME-TOWER\nG1 X90 Y90 E1\n;TYPE:Wipe tower\nG1 X-9 Y90 E1\n"
      ";TYPE:Custom\nG1 X99 Y99 E1\n;TYPE:\nG1 X80 Y10 E1\n";
  const ObjectFrames f = FindObjectFrames(ReadToolpath(Square(prusa_start, rest)));
  ASSERT_EQ(f.frames.size(), 1u);
  ExpectBox(f.frames[0].box, {20, 20, 0.2}, {30, 30, 0.2});
  EXPECT_NEAR(f.frames[0].box.floor, 0.0, 1e-9);  // layer 0 at 0.2, nothing below it
  EXPECT_EQ(f.frames[0].moves, 4);
}

TEST(PaintFrames, AnObjectOnARaftHasItsFloorOnTheRaft) {
  // Two raft layers (support) at 0.3 and 0.6, then the object's layer at 0.9, 0.3 thick.
  const Toolpath tp = ReadToolpath(
      "M83\n;LAYER_CHANGE\n;Z:0.3\n;HEIGHT:0.3\n;TYPE:Support material\nG1 X0 Y0 Z0.3\n"
      "G1 X50 Y0 E2\n;LAYER_CHANGE\n;Z:0.6\n;HEIGHT:0.3\n;TYPE:Support material interface\n"
      "G1 Z0.6\nG1 X0 Y0 E2\n;LAYER_CHANGE\n;Z:0.9\n;HEIGHT:0.3\n;TYPE:External perimeter\n"
      "G1 X10 Y10 Z0.9\nG1 X20 Y10 E1\n");
  const ObjectFrames f = FindObjectFrames(tp);
  ASSERT_EQ(f.frames.size(), 1u);
  ExpectBox(f.frames[0].box, {10, 10, 0.9}, {20, 10, 0.9});
  EXPECT_NEAR(f.frames[0].box.floor, 0.6, 1e-6);  // 0.9 less the layer's 0.3
}

TEST(PaintFrames, EachLabelledObjectIsItsOwnFrame) {
  const std::string body = ";LAYER_CHANGE\n;Z:0.2\n;TYPE:External perimeter\nG1 Z0.2\n";
  struct Case {
    std::string start_a, stop_a, start_b, stop_b;
    std::string name_a, name_b;
  };
  const Case cases[] = {
      {"; printing object box.stl id:0 copy 0\n", "; stop printing object box.stl id:0 copy 0\n",
       "; printing object cyl.stl id:1 copy 0\n", "; stop printing object cyl.stl id:1 copy 0\n",
       "box.stl id:0 copy 0", "cyl.stl id:1 copy 0"},
      {";MESH:/tmp/box.stl\n", ";MESH:NONMESH\n", ";MESH:/tmp/cyl.stl\n", ";MESH:NONMESH\n",
       "/tmp/box.stl", "/tmp/cyl.stl"},
      {"; start printing object, unique label id: 15\n",
       "; stop printing object, unique label id: 15\n",
       "; start printing object, unique label id: 16\n",
       "; stop printing object, unique label id: 16\n", "15", "16"},
      {"EXCLUDE_OBJECT_START NAME=box_id_0_copy_0\n", "EXCLUDE_OBJECT_END NAME=box_id_0_copy_0\n",
       "EXCLUDE_OBJECT_START NAME=cyl_id_1_copy_0\n", "EXCLUDE_OBJECT_END NAME=cyl_id_1_copy_0\n",
       "box_id_0_copy_0", "cyl_id_1_copy_0"},
      {"M486 S0\nM486 Abox\nM486 S0\n", "M486 S-1\n", "M486 S1\nM486 Acyl\nM486 S1\n", "M486 S-1\n",
       "box", "cyl"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name_a);
    // Object a at x 0..10, b at x 50..60; a travel between them outside any label; a second
    // layer in which each object comes back.
    const std::string text = "M83\n" + body + c.start_a + "G1 X0 Y0\nG1 X10 Y0 E1\n" + c.stop_a +
                             "G1 X40 Y5\n" + c.start_b + "G1 X50 Y5\nG1 X60 Y8 E1\n" + c.stop_b +
                             ";LAYER_CHANGE\n;Z:0.4\n" + c.start_a +
                             "G1 Z0.4\nG1 X0 Y1\nG1 X0 Y2 E1\n" + c.stop_a + c.start_b +
                             "G1 X55 Y8\nG1 X55 Y9 E1\n" + c.stop_b;
    const ObjectFrames f = FindObjectFrames(ReadToolpath(text));
    ASSERT_EQ(f.frames.size(), 2u);
    EXPECT_EQ(f.frames[0].name, c.name_a);
    EXPECT_EQ(f.frames[1].name, c.name_b);
    ExpectBox(f.frames[0].box, {0, 0, 0.2}, {10, 2, 0.4});
    ExpectBox(f.frames[1].box, {50, 5, 0.2}, {60, 9, 0.4});
    EXPECT_EQ(f.frames[0].moves, 2);
    EXPECT_EQ(f.frames[1].moves, 2);
  }
}

TEST(PaintFrames, AFileLabelledTwiceIsReadByItsFirstLabels) {
  // PrusaSlicer's comments and the firmware's M486 label the same object.
  const Toolpath tp = ReadToolpath(
      "M83\n;LAYER_CHANGE\n;TYPE:External perimeter\n; printing object box.stl id:0 copy 0\n"
      "M486 S0\nG1 X0 Y0\nG1 X10 Y0 E1\nM486 S-1\n; stop printing object box.stl id:0 copy 0\n");
  ASSERT_EQ(tp.objects.size(), 1u);
  EXPECT_EQ(tp.objects[0], "box.stl id:0 copy 0");
  EXPECT_EQ(tp.moves[1].object, 0);
}

TEST(PaintFrames, WithoutFeatureMarkersEveryExtrusionIsTheFrameWithAWarning) {
  const ObjectFrames f =
      FindObjectFrames(ReadToolpath("M83\nG1 F200 E3\nG1 X1 Y1\nG1 X5 Y1 E1\nG1 X5 Y4 E1\n"));
  ASSERT_EQ(f.frames.size(), 1u);
  ExpectBox(f.frames[0].box, {1, 1, 0}, {5, 4, 0});  // the prime at an unknown position is not
  ASSERT_EQ(f.warnings.size(), 1u);
  EXPECT_NE(f.warnings[0].find("no walls, skins or infill"), std::string::npos);
  EXPECT_THROW(FindObjectFrames(ReadToolpath("M83\nG1 X1 Y1\n")), Error);
}

TEST(PaintFrames, ColorSpecsPerObject) {
  ObjectFrames f;
  f.frames = {{"box.stl id:0 copy 0", {}, 1}, {"/home/u/cyl.stl", {}, 1}, {"15", {}, 1}};
  const auto specs = FrameColorSpecs(
      f, {"box=gradient:z:#ff0000,#0000ff", "gradient:z:#000000,#ffffff", "cyl.stl=tool"});
  ASSERT_EQ(specs.size(), 3u);
  EXPECT_EQ(specs[0], "gradient:z:#ff0000,#0000ff");
  EXPECT_EQ(specs[1], "tool");
  EXPECT_EQ(specs[2], "gradient:z:#000000,#ffffff");  // the default
  EXPECT_TRUE(FrameNamed(f.frames[0], "box.stl"));
  EXPECT_TRUE(FrameNamed(f.frames[0], "box.stl id:0 copy 0"));
  EXPECT_TRUE(FrameNamed(f.frames[1], "cyl"));
  EXPECT_FALSE(FrameNamed(f.frames[1], "cy"));
  auto error = [&](const std::vector<std::string>& entries) {
    try {
      FrameColorSpecs(f, entries);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error({"tool", "tool:#ff0000"}).find("second colour source"), std::string::npos);
  EXPECT_NE(error({"tool", "sphere=tool"}).find("no object named 'sphere'"), std::string::npos);
  EXPECT_NE(error({"box=tool"}).find("no colour source for object '/home/u/cyl.stl'"),
            std::string::npos);
  EXPECT_NE(error({"box=cube"}).find("not a colour source"), std::string::npos);
}

}  // namespace
}  // namespace fusedep
