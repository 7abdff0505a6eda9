// fusedep paint end to end on real PrusaSlicer slices: outputs, the painted G-code read back,
// the planners' order on visible DeltaE, and bad input (exit 1, one line, no outputs).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "image/image.h"
#include "support/painted_gcode.h"
#include "support/run_cli.h"
#include "support/temp_dir.h"
#include "util/files.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using testing::PaintData;
using testing::Quote;
using testing::RunFusedep;

// Vertical stripes of two colours, `stripes` of them across.
fs::path StripesPng(const testing::TempDir& dir, int stripes) {
  Image img;
  img.width = 8 * stripes;
  img.height = 8;
  img.rgb.resize(img.Pixels() * 3);
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      const bool a = (x / 8) % 2 == 0;
      const std::uint8_t c[3] = {static_cast<std::uint8_t>(a ? 255 : 32),
                                 static_cast<std::uint8_t>(a ? 32 : 96),
                                 static_cast<std::uint8_t>(a ? 32 : 255)};
      for (int i = 0; i < 3; ++i)
        img.rgb[(static_cast<std::size_t>(y) * img.width + x) * 3 + i] = c[i];
    }
  const fs::path p = dir / "stripes.png";
  SavePng(p, img);
  return p;
}

// The four files of a successful `fusedep paint`.
void ExpectPaintOutputs(const fs::path& out) {
  for (const char* f : {"painted.gcode", "preview.png", "metrics.json", "layers.svg"})
    EXPECT_TRUE(fs::is_regular_file(out / f)) << f;
}

class CliPaint : public testing::SlicingCliTest {
 protected:
  // `fusedep paint GCODE --color SOURCE -o OUT --nozzle NOZZLE` with the planner arguments given.
  testing::CliResult Paint(const std::string& gcode, const std::string& source, const fs::path& out,
                           const std::string& planners, const std::string& nozzle) const {
    return RunFusedep("paint " + Quote(gcode) + " --color " + Quote(source) + " -o " +
                          Quote(out.string()) + " " + planners + " --nozzle " +
                          Quote(PaintData(nozzle).string()),
                      Env());
  }
};

TEST_F(CliPaint, PaintsARealSliceAndTheGcodeReadsBack) {
  const std::string gcode = Slice("vase");
  const fs::path out = dir_ / "out";
  const auto r = Paint(gcode, "image:" + StripesPng(dir_, 6).string() + ":cylinder", out,
                       "--planner delay", "tests/data/paint/small-nozzle.json");
  ASSERT_EQ(r.status, 0) << r.output;
  ExpectPaintOutputs(out);
  const auto m = nlohmann::json::parse(ReadFile(out / "metrics.json"));
  for (const char* k : {"de76_mean", "de76_p95", "de2000_mean", "de2000_p95", "steps",
                        "moves_added", "filament_mm", "print_seconds", "visible_steps"})
    EXPECT_TRUE(m.contains(k)) << k;
  EXPECT_GT(m["visible_steps"].get<int>(), 0);
  EXPECT_LT(m["visible_steps"].get<int>(), m["steps"].get<int>());  // infill and inner walls
  EXPECT_GT(m["moves_added"].get<int>(), 0);
  const Image preview = LoadImage(out / "preview.png");
  EXPECT_EQ(preview.width, 2 * 360);
  EXPECT_EQ(preview.height, 2 * 360);

  const std::string original = ReadFile(gcode), painted = ReadFile(out / "painted.gcode");
  const auto c =
      testing::CheckCorrespondence(testing::RunGcode(original, 5), testing::RunGcode(painted, 5));
  EXPECT_EQ(c.pieces, m["moves_added"].get<int>());
  EXPECT_NE(painted.find("\nM165 A"), std::string::npos);
  EXPECT_NE(ReadFile(out / "layers.svg").find("<polyline"), std::string::npos);
}

// Visible DeltaE76 must order optimal < delay < naive: on stripes projected from the front and
// on colour bands along Z.
TEST_F(CliPaint, OptimalBeatsDelayBeatsNaiveOnVisibleSteps) {
  const std::string gcode = Slice("box");
  // Stripes with a small chamber (colour changes within a wall); colour bands along Z with the
  // shipped nozzle (changes within a few layers).
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"image:" + StripesPng(dir_, 4).string() + ":-y", "tests/data/paint/small-nozzle.json"},
      {"gradient:z:#ff2020,#2060ff,#ff2020,#2060ff,#ff2020,#2060ff", "data/nozzles/default.json"}};
  for (const auto& [source, nozzle] : cases) {
    SCOPED_TRACE(source);
    const fs::path out = dir_ / "order";
    const auto r = Paint(gcode, source, out, "--planner optimal --compare delay,naive", nozzle);
    ASSERT_EQ(r.status, 0) << r.output;
    const auto m = nlohmann::json::parse(ReadFile(out / "metrics.json"));
    const double optimal = m["de76_mean"], delay = m["baselines"][0]["de76_mean"],
                 naive = m["baselines"][1]["de76_mean"];
    EXPECT_EQ(m["baselines"][0]["planner"], "delay");
    EXPECT_LT(optimal, delay);
    EXPECT_LT(delay, naive);
  }
}

// A PrusaSlicer slice of the textured test mesh painted from the mesh itself.
TEST_F(CliPaint, PaintsASliceOfATexturedMesh) {
  const fs::path mesh = PaintData("tests/data/paint/textured-cylinder.obj");
  const fs::path gcode = dir_ / "textured.gcode";
  testing::Slice(mesh, PaintData("data/slicer/prusa-0.4mm.ini"), gcode);
  const fs::path out = dir_ / "mesh";
  const auto r = Paint(gcode.string(), "mesh:" + mesh.string(), out,
                       "--planner delay --compare naive", "tests/data/paint/small-nozzle.json");
  ASSERT_EQ(r.status, 0) << r.output;
  ExpectPaintOutputs(out);
  const auto m = nlohmann::json::parse(ReadFile(out / "metrics.json"));
  EXPECT_GT(m["mix_changes"].get<int>(), 4);  // four texture bands around, a cap colour on top
  EXPECT_LT(m["de76_mean"].get<double>(), m["baselines"][0]["de76_mean"].get<double>());
  const auto c = testing::CheckCorrespondence(
      testing::RunGcode(ReadFile(gcode), 5), testing::RunGcode(ReadFile(out / "painted.gcode"), 5));
  EXPECT_EQ(c.pieces, m["moves_added"].get<int>());
}

TEST_F(CliPaint, BadInputIsOneLineAndNoOutput) {
  const fs::path ok = Slice("box");
  struct Case {
    std::string gcode, color, expect;
  };
  auto file = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir_ / name) << text;
    return (dir_ / name).string();
  };
  // Meshes beside copies of the test mesh's files: a texture that is not there, no MTL, no UVs.
  const std::string obj = ReadFile(PaintData("tests/data/paint/textured-cylinder.obj"));
  fs::copy_file(PaintData("tests/data/paint/stripes.png"), dir_ / "stripes.png");
  file("missing-tex.mtl", "newmtl side\nmap_Kd nothere.png\nnewmtl cap\nKd 1 0 0\n");
  file("plain.mtl", "newmtl side\nmap_Kd stripes.png\nnewmtl cap\nKd 1 0 0\n");
  auto with_mtl = [&](const std::string& name, const std::string& mtl) {
    std::string text = obj;
    const auto p = text.find("textured-cylinder.mtl");
    text.replace(p, std::string("textured-cylinder.mtl").size(), mtl);
    return file(name, text);
  };
  std::string no_uv = obj;
  no_uv.replace(no_uv.find("textured-cylinder.mtl"), 21, "plain.mtl");
  for (std::size_t p = 0; (p = no_uv.find("\nvt ", p)) != std::string::npos;)
    no_uv.erase(p + 1, no_uv.find('\n', p + 1) - p);
  for (std::size_t p = 0; (p = no_uv.find('/', p)) != std::string::npos;)
    no_uv.erase(p, no_uv.find_first_of(" \n", p) - p);
  const std::vector<Case> cases = {
      {ok.string(), "mesh:" + with_mtl("missing-tex.obj", "missing-tex.mtl"), "nothere.png"},
      {ok.string(), "mesh:" + with_mtl("missing-mtl.obj", "absent.mtl"), "absent.mtl"},
      {ok.string(), "mesh:" + file("no-uv.obj", no_uv), "no UVs"},
      {ok.string(), "mesh:" + PaintData("tests/data/paint/textured-cylinder.obj").string(),
       "does not match"},
      {file("nan.gcode", "M83\nG1 X1 E1\nG1 Xnan Y2 E1\n"), "gradient:z:#ff0000,#0000ff", "line 3"},
      {file("mode.gcode", "G1 X1 E1\n"), "gradient:z:#ff0000,#0000ff", "extrusion mode"},
      {file("mixed.gcode", "M82\nG1 X1 E1\nM83\nG1 X2 E1\n"), "gradient:z:#ff0000,#0000ff",
       "mixed extrusion mode"},
      {file("arc.gcode", "M83\nG1 X1 E1\nG3 X2 Y2 I1 J0 E1\n"), "gradient:z:#ff0000,#0000ff",
       "arc_fitting"},
      {ok.string(), "image:" + (dir_ / "missing.png").string(), "missing.png"},
      {ok.string(), "gradient:z:#ff0000", "two colours"},
      {ok.string(), "texture:x.obj", "unknown colour source"},
      {(dir_ / "absent.gcode").string(), "gradient:z:#ff0000,#0000ff", "absent.gcode"},
  };
  for (const Case& c : cases) {
    const fs::path out = dir_ / "bad";
    const auto r = RunFusedep(
        "paint " + Quote(c.gcode) + " --color " + Quote(c.color) + " -o " + Quote(out.string()),
        Env());
    EXPECT_EQ(r.status, 1) << c.gcode << " " << c.color << ": " << r.output;
    EXPECT_NE(r.output.find("fusedep: error: "), std::string::npos) << r.output;
    EXPECT_NE(r.output.find(c.expect), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    EXPECT_FALSE(fs::exists(out / "painted.gcode")) << c.gcode;
    EXPECT_FALSE(fs::exists(out / "metrics.json")) << c.gcode;
  }
}

}  // namespace
}  // namespace fusedep
