// fusedep paint on what slicers really write around an object: an intro line in the start code,
// supports, a raft (none of which may move the object's frame: the mixes on the object's walls
// stay those of the plain slice), a textured mesh sliced on a raft, and a plate of two objects
// painted each in its own frame. Real PrusaSlicer slices; the painted files read back.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "image/image.h"
#include "support/painted_gcode.h"
#include "support/run_cli.h"
#include "support/slices.h"
#include "support/temp_dir.h"
#include "util/files.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using testing::PaintData;
using testing::Quote;

// Two vertical bands, `left` then `right` (64 x 2 px: bilinear sampling blends them over 1/64 of
// the width).
fs::path Bands(const fs::path& file, std::array<std::uint8_t, 3> left,
               std::array<std::uint8_t, 3> right) {
  Image img;
  img.width = 64;
  img.height = 2;
  img.rgb.resize(img.Pixels() * 3);
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x)
      for (int i = 0; i < 3; ++i)
        img.rgb[(static_cast<std::size_t>(y) * img.width + x) * 3 + i] = (x < 32 ? left : right)[i];
  SavePng(file, img);
  return file;
}

constexpr std::array<std::uint8_t, 3> kRed{230, 40, 40}, kBlue{40, 70, 230};

// Where the gamut table is cached for every paint test.
std::string Env() {
  return "FUSEDEP_CACHE_DIR=" +
         Quote((fs::temp_directory_path() / "fusedep-paint-test-cache").string());
}

struct Painted {
  nlohmann::json metrics;
  testing::RunProgram program;
};

// `fusedep paint GCODE --color ... -o OUT --planner naive` with the small test nozzle; checks the
// exit status and that the painted file corresponds to the original move for move.
Painted PaintNaive(const fs::path& gcode, const std::string& colors, const fs::path& out) {
  const auto r = testing::RunFusedep("paint " + Quote(gcode.string()) + " " + colors + " -o " +
                                         Quote(out.string()) + " --planner naive --nozzle " +
                                         Quote(PaintData("tests/data/paint/small-nozzle.json")),
                                     Env());
  EXPECT_EQ(r.status, 0) << r.output;
  Painted p;
  if (r.status != 0) return p;
  p.metrics = nlohmann::json::parse(ReadFile(out / "metrics.json"));
  p.program = testing::RunGcode(ReadFile(out / "painted.gcode"), 5);
  const auto c = testing::CheckCorrespondence(testing::RunGcode(ReadFile(gcode), 5), p.program);
  EXPECT_EQ(c.pieces, p.metrics["moves_added"].get<int>());
  return p;
}

// A frame's x and y extent and its height above its floor, from metrics.json.
std::array<double, 5> FrameShape(const nlohmann::json& frame) {
  return {frame["lo"][0], frame["lo"][1], frame["hi"][0], frame["hi"][1],
          frame["hi"][2].get<double>() - frame["floor"].get<double>()};
}

// The mushroom (a wide cap over a thin stem: PrusaSlicer supports the cap) sliced plainly and
// painted once for every test of the suite: red and blue bands projected from the front.
class CliPaintFrames : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!testing::HavePrusaSlicer()) return;
    dir_ = new testing::TempDir();
    Bands(*dir_ / "bands.png", kRed, kBlue);
    testing::SliceWith(PaintData("data/models/mushroom.stl"), "", *dir_ / "plain.gcode");
    plain_ = new Painted(PaintNaive(*dir_ / "plain.gcode", Source(), *dir_ / "plain"));
  }
  static void TearDownTestSuite() {
    delete plain_;
    delete dir_;
    plain_ = nullptr;
    dir_ = nullptr;
  }
  void SetUp() override {
    if (!testing::HavePrusaSlicer()) GTEST_SKIP() << "prusa-slicer is not installed";
  }
  static std::string Source() {
    return "--color " + Quote("image:" + (*dir_ / "bands.png").string() + ":-y");
  }
  // Slices the mushroom with `extra` settings, paints it as the plain slice was, and expects the
  // same frame and the same mixes on the object's outer walls.
  void ExpectSameAsPlain(const std::string& name, const std::string& extra) {
    const fs::path gcode = *dir_ / (name + ".gcode");
    testing::SliceWith(PaintData("data/models/mushroom.stl"), extra, gcode);
    const Painted p = PaintNaive(gcode, Source(), *dir_ / name);
    ASSERT_TRUE(p.metrics.is_object());
    ASSERT_EQ(p.metrics["frames"].size(), 1u);
    const auto shape = FrameShape(p.metrics["frames"][0]),
               plain = FrameShape(plain_->metrics["frames"][0]);
    for (int i = 0; i < 5; ++i) EXPECT_NEAR(shape[i], plain[i], 1e-6) << i;
    // The walls match move for move, but near the colour edge (the frame's middle in x).
    const auto& frame = plain_->metrics["frames"][0];
    const double edge = 0.5 * (frame["lo"][0].get<double>() + frame["hi"][0].get<double>());
    const auto c = testing::CompareWallMixes(testing::WallMixes(p.program),
                                             testing::WallMixes(plain_->program), 0.02, edge, 1.0);
    EXPECT_GT(c.matched, 300);
    EXPECT_LT(c.differing, c.matched / 50) << c.differing << " of " << c.matched;
  }
  static testing::TempDir* dir_;
  static Painted* plain_;
};

testing::TempDir* CliPaintFrames::dir_ = nullptr;
Painted* CliPaintFrames::plain_ = nullptr;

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
