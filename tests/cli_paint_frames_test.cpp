// fusedep paint on what slicers really write around an object: an intro line in the start code,
// supports, a raft (none of which may move the object's frame: the mixes on the object's walls
// stay those of the plain slice), a textured mesh sliced on a raft, and a plate of two objects
// painted each in its own frame. Real PrusaSlicer slices; the painted files read back.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "image/image.h"
#include "support/paint_runs.h"
#include "support/painted_gcode.h"
#include "support/run_cli.h"
#include "support/slices.h"
#include "support/temp_dir.h"
#include "util/files.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using testing::Bands;
using testing::kBlue;
using testing::kRed;
using testing::PaintData;
using testing::Painted;
using testing::PaintNaive;
using testing::Quote;

// The mushroom (a wide cap over a thin stem: PrusaSlicer supports the cap) sliced plainly and
// painted once for every test of the suite: red and blue bands projected from the front.
class CliPaintFrames : public testing::PlainPaintSuite {
 protected:
  static void SetUpTestSuite() {
    Start([](const fs::path& gcode) {
      testing::SliceWith(PaintData("data/models/mushroom.stl"), "", gcode);
    });
  }
  void SetUp() override {
    if (!testing::HavePrusaSlicer()) GTEST_SKIP() << "prusa-slicer is not installed";
  }
  // Slices the mushroom with `extra` settings, paints it as the plain slice was, and expects the
  // same frame and the same mixes on the object's outer walls.
  void ExpectSameAsPlain(const std::string& name, const std::string& extra) {
    const fs::path gcode = *dir_ / (name + ".gcode");
    testing::SliceWith(PaintData("data/models/mushroom.stl"), extra, gcode);
    testing::ExpectSameWallMixes(PaintNaive(gcode, Source(), *dir_ / name), Plain());
  }
};

TEST_F(CliPaintFrames, AnIntroLineInTheStartCodeLeavesTheObjectsMixesUnchanged) {
  // PrusaSlicer's stock start code for its printers draws a purge line at y = -3 mm.
  ExpectSameAsPlain("intro",
                    "start_gcode = G90\\nM83\\nG28\\nG1 Y-3 F1000\\nG1 Z0.2 F720\\nG92 E0\\n"
                    "G1 X60 E9 F1000 ; intro line\\nG1 X100 E12.5 F1000 ; intro line\\nG92 E0");
}

TEST_F(CliPaintFrames, SupportsLeaveTheObjectsMixesUnchanged) {
  // The supports' first layer spreads about 4 mm beyond the cap on every side.
  ExpectSameAsPlain("supports", "support_material = 1\nsupport_material_auto = 1");
}

TEST_F(CliPaintFrames, ARaftLeavesTheObjectsMixesUnchanged) {
  ExpectSameAsPlain("raft", "raft_layers = 2\nsupport_material = 1");
}

// The textured test mesh on a raft (support material 1.5 mm wider than the object on every side,
// the object lifted by the raft): the mesh is placed on the object's frame and paints as the
// plain slice does.
TEST_F(CliPaintFrames, ATexturedMeshSlicedWithSupportsPaints) {
  const fs::path mesh = PaintData("tests/data/paint/textured-cylinder.obj");
  testing::SliceWith(mesh, "", *dir_ / "mesh-plain.gcode");
  testing::SliceWith(mesh, "raft_layers = 2\nsupport_material = 1", *dir_ / "mesh-raft.gcode");
  const std::string source = "--color " + Quote("mesh:" + mesh.string());
  const Painted plain = PaintNaive(*dir_ / "mesh-plain.gcode", source, *dir_ / "mesh-plain");
  const Painted raft = PaintNaive(*dir_ / "mesh-raft.gcode", source, *dir_ / "mesh-raft");
  ASSERT_TRUE(raft.metrics.is_object());
  EXPECT_GT(raft.metrics["frames"][0]["floor"].get<double>(), 0.3);  // on the raft
  EXPECT_GT(raft.metrics["mix_changes"].get<int>(), 4);
  const auto c = testing::CompareWallMixes(testing::WallMixes(raft.program),
                                           testing::WallMixes(plain.program), 0.1);
  // The texture's bands blend over millimetres, so steps cut at other places differ a little.
  EXPECT_GT(c.matched, 500);
  EXPECT_LT(c.differing, c.matched / 20) << c.differing << " of " << c.matched;
}

// The textured test mesh as exporters write it: an MTL from Windows (map_Kd .\\stripes.png, with
// options), which paints as the original with a warning; and the same cylinder coloured by its
// vertices (MeshLab's v x y z r g b), red at the bottom and blue at the top.
TEST_F(CliPaintFrames, MeshesAsExportersWriteThemPaint) {
  const fs::path mesh = PaintData("tests/data/paint/textured-cylinder.obj");
  const fs::path gcode = *dir_ / "exported.gcode";
  testing::SliceWith(mesh, "", gcode);
  const Painted plain =
      PaintNaive(gcode, "--color " + Quote("mesh:" + mesh.string()), *dir_ / "exported-plain");
  const fs::path copy = *dir_ / "windows";
  fs::create_directories(copy);
  fs::copy_file(PaintData("tests/data/paint/stripes.png"), copy / "stripes.png");
  std::ofstream(copy / "textured-cylinder.mtl")
      << "newmtl side\r\nKd 0.8 0.8 0.8\r\nmap_Kd -s 1 1 1 -o 0 0 0 .\\stripes.png\r\n"
         "newmtl cap\r\nKd 0.5 0.25 0.125\r\n";
  fs::copy_file(mesh, copy / "textured-cylinder.obj");
  const Painted windows =
      PaintNaive(gcode, "--color " + Quote("mesh:" + (copy / "textured-cylinder.obj").string()),
                 *dir_ / "exported-windows");
  EXPECT_NE(windows.output.find("warning: "), std::string::npos) << windows.output;
  EXPECT_NE(windows.output.find("read as 'stripes.png'"), std::string::npos) << windows.output;
  ASSERT_TRUE(windows.metrics.is_object());
  EXPECT_EQ(windows.metrics["warnings"].size(), 1u);
  const auto c = testing::CompareWallMixes(testing::WallMixes(windows.program),
                                           testing::WallMixes(plain.program), 1e-9);
  EXPECT_GT(c.matched, 500);
  EXPECT_EQ(c.differing, 0);
  // Vertex colours: each vertex red to blue with its height, no MTL.
  std::string obj;
  for (const std::string& line : testing::SplitLines(ReadFile(mesh))) {
    if (line.rfind("mtllib", 0) == 0 || line.rfind("usemtl", 0) == 0) continue;
    if (line.rfind("v ", 0) == 0) {
      const double z = std::stod(line.substr(line.rfind(' ')));
      obj += line + " " + std::to_string(1 - z / 12) + " 0 " + std::to_string(z / 12) + "\n";
    } else {
      obj += line + "\n";
    }
  }
  std::ofstream(*dir_ / "vertex-colours.obj") << obj;
  const Painted vc =
      PaintNaive(gcode, "--color " + Quote("mesh:" + (*dir_ / "vertex-colours.obj").string()),
                 *dir_ / "exported-vc");
  std::vector<double> bottom, top;
  for (const auto& m : vc.program.moves)
    if (m.deposit > 0 && testing::IsOuterWall(m.type) && !m.mix.empty()) {
      if (m.z1 < 1.5 && bottom.empty()) bottom = m.mix;
      if (m.z1 > 11) top = m.mix;
    }
  ASSERT_FALSE(bottom.empty());
  ASSERT_FALSE(top.empty());
  double d = 0;
  for (std::size_t i = 0; i < top.size(); ++i) d = std::max(d, std::abs(top[i] - bottom[i]));
  EXPECT_GT(d, 0.2);
}

// A plate of a box and a cylinder, each labelled, with a different image each (red | blue on the
// box, blue | red on the cylinder): each object's left half takes its own image's left colour.
TEST_F(CliPaintFrames, APlateOfTwoObjectsPaintsEachInItsOwnFrame) {
  const fs::path gcode = *dir_ / "plate.gcode";
  testing::SliceWith(PaintData("data/models/box.stl"), "gcode_label_objects = 1", gcode,
                     "--merge '" + PaintData("data/models/cylinder.stl").string() + "'");
  const fs::path a = *dir_ / "red-blue.png", b = *dir_ / "blue-red.png";
  Bands(a, kRed, kBlue);
  Bands(b, kBlue, kRed);
  const Painted p = PaintNaive(gcode,
                               "--color " + Quote("box=image:" + a.string() + ":-y") + " --color " +
                                   Quote("cylinder=image:" + b.string() + ":-y"),
                               *dir_ / "plate");
  ASSERT_TRUE(p.metrics.is_object());
  ASSERT_EQ(p.metrics["frames"].size(), 2u);
  // The object of each move from the labels, read here; its x extent from its own moves.
  std::vector<int> object_of_line(p.program.lines.size(), -1);
  int object = -1;
  for (std::size_t i = 0; i < p.program.lines.size(); ++i) {
    const std::string& l = p.program.lines[i];
    if (l.rfind("; printing object box.stl", 0) == 0) object = 0;
    if (l.rfind("; printing object cylinder.stl", 0) == 0) object = 1;
    if (l.rfind("; stop printing object", 0) == 0) object = -1;
    object_of_line[i] = object;
  }
  std::array<double, 2> lo{1e9, 1e9}, hi{-1e9, -1e9};
  for (const auto& m : p.program.moves)
    if (const int o = object_of_line[m.line]; o >= 0 && testing::IsOuterWall(m.type)) {
      lo[o] = std::min(lo[o], m.x1);
      hi[o] = std::max(hi[o], m.x1);
    }
  ASSERT_LT(hi[0], lo[1]);  // the box left of the cylinder
  // The median mix (per fraction) on each object's left and right third.
  std::array<std::array<std::vector<std::vector<double>>, 2>, 2> mixes;
  for (const auto& m : p.program.moves) {
    const int o = object_of_line[m.line];
    if (o < 0 || !testing::IsOuterWall(m.type) || m.deposit <= 0 || m.mix.empty()) continue;
    const double f = (m.x1 - lo[o]) / (hi[o] - lo[o]);
    if (f > 1.0 / 3 && f < 2.0 / 3) continue;
    mixes[o][f >= 2.0 / 3].push_back(m.mix);
  }
  std::array<std::array<std::vector<double>, 2>, 2> median;
  std::array<std::array<int, 2>, 2> count{};
  for (int o = 0; o < 2; ++o)
    for (int side = 0; side < 2; ++side) {
      auto& v = mixes[o][side];
      count[o][side] = static_cast<int>(v.size());
      if (v.empty()) continue;
      for (std::size_t i = 0; i < v[0].size(); ++i) {
        std::vector<double> c;
        for (const auto& mix : v) c.push_back(mix[i]);
        std::nth_element(c.begin(), c.begin() + c.size() / 2, c.end());
        median[o][side].push_back(c[c.size() / 2]);
      }
    }
  auto distance = [&](int o1, int s1, int o2, int s2) {
    double d = 0;
    for (std::size_t i = 0; i < median[o1][s1].size(); ++i)
      d = std::max(d, std::abs(median[o1][s1][i] - median[o2][s2][i]));
    return d;
  };
  for (int o = 0; o < 2; ++o)
    for (int s = 0; s < 2; ++s) ASSERT_GT(count[o][s], 20) << o << " " << s;
  EXPECT_GT(distance(0, 0, 0, 1), 0.2);   // the box's left differs from its right
  EXPECT_GT(distance(1, 0, 1, 1), 0.2);   // and the cylinder's
  EXPECT_LT(distance(0, 0, 1, 1), 0.02);  // red on the box's left and the cylinder's right
  EXPECT_LT(distance(0, 1, 1, 0), 0.02);  // blue on the box's right and the cylinder's left
}

}  // namespace
}  // namespace fusedep
