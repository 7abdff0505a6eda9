// fusedep paint as a slicer's post-processing script: run by PrusaSlicer's own CLI
// (--post-process), it edits the exported file in place (keeping a backup) with its options from
// a file; from the environment's options file it prints one line; the command line wins over the
// file; bad options, or a file painted already, leave the G-code untouched; and the Cura script
// (scripts/cura/FusedepPaint.py) paints what Cura's plugin hands it.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "support/paint_runs.h"
#include "support/temp_dir.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using testing::PaintData;
using testing::Quote;
using testing::RunFusedep;

void Write(const fs::path& file, const std::string& text) { std::ofstream(file) << text; }

class CliPaintPostProcess : public ::testing::Test {
 protected:
  void SetUp() override {
    testing::Bands(dir_ / "bands.png", testing::kRed, testing::kBlue);
    // Paths relative to the options file: the image and the output folder.
    Write(dir_ / "paint.json",
          "{\"color\": \"image:bands.png:-y\", \"planner\": \"delay\", \"backup\": true,\n"
          " \"output\": \"report\", \"nozzle\": " +
              nlohmann::json(PaintData("tests/data/paint/small-nozzle.json").string()).dump() +
              ", \"cache_dir\": " +
              nlohmann::json((fs::temp_directory_path() / "fusedep-paint-test-cache").string())
                  .dump() +
              "}\n");
  }
  testing::TempDir dir_;
};

TEST_F(CliPaintPostProcess, PrusaSlicersPostProcessingEditsTheFileInPlace) {
  if (!testing::HavePrusaSlicer()) GTEST_SKIP() << "prusa-slicer is not installed";
  const fs::path model = PaintData("data/models/mushroom.stl");
  const fs::path painted = dir_ / "painted.gcode";
  // The line a user pastes into PrusaSlicer's "Post-processing scripts" (README).
  const std::string script =
      std::string(FUSEDEP_BINARY) + " paint --in-place --config " + (dir_ / "paint.json").string();
  testing::SliceWith(model, "", painted, "--post-process '" + script + "'");
  const std::string text = ReadFile(painted);
  ASSERT_NE(text.find("\n; painted by fusedep "), std::string::npos);
  // The backup is the slicer's own file of this run (its settings name the script; PrusaSlicer's
  // slices differ in the last digits from run to run, so no other slice is compared byte for byte).
  const std::string original = ReadFile(painted.string() + ".bak");
  EXPECT_EQ(original.find("; painted by fusedep"), std::string::npos);
  EXPECT_NE(original.find("\n; post_process = \"" + script + "\""), std::string::npos);
  // The painted file reads back against it move for move, with the planned mixes in force.
  const auto m = nlohmann::json::parse(ReadFile(dir_ / "report" / "metrics.json"));
  const auto program = testing::RunGcode(text, 5);
  const auto c = testing::CheckCorrespondence(testing::RunGcode(original, 5), program);
  EXPECT_EQ(c.pieces, m["moves_added"].get<int>());
  EXPECT_GT(m["mix_changes"].get<int>(), 20);
  EXPECT_TRUE(fs::exists(dir_ / "report" / "preview.png"));
  EXPECT_FALSE(fs::exists(dir_ / "report" / "painted.gcode"));
}

TEST_F(CliPaintPostProcess, OptionsFromTheEnvironmentAndOneLine) {
  if (!testing::HavePrusaSlicer()) GTEST_SKIP() << "prusa-slicer is not installed";
  const fs::path gcode = dir_ / "box.gcode";
  testing::SliceWith(PaintData("data/models/box.stl"), "", gcode);
  const std::string original = ReadFile(gcode);
  const std::string env = testing::Env() +
                          " FUSEDEP_PAINT_CONFIG=" + Quote((dir_ / "paint.json").string()) +
                          " SLIC3R_PP_OUTPUT_NAME=/home/u/box.gcode";
  // --planner on the command line wins over the file's "delay".
  const auto r = RunFusedep("paint --in-place --planner naive " + Quote(gcode.string()), env);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  EXPECT_NE(r.output.find("painted in place for /home/u/box.gcode (naive)"), std::string::npos)
      << r.output;
  const auto m = nlohmann::json::parse(ReadFile(dir_ / "report" / "metrics.json"));
  EXPECT_EQ(m["planner"], "naive");
  EXPECT_EQ(ReadFile(gcode.string() + ".bak"), original);
  const std::string painted = ReadFile(gcode);
  // A second run refuses the painted file and leaves it as it is.
  const auto again = RunFusedep("paint --in-place " + Quote(gcode.string()), env);
  EXPECT_EQ(again.status, 1);
  EXPECT_NE(again.output.find("already painted by fusedep"), std::string::npos) << again.output;
  EXPECT_EQ(ReadFile(gcode), painted);
}

TEST_F(CliPaintPostProcess, BadOptionsLeaveTheFileUntouched) {
  const fs::path gcode = dir_ / "small.gcode";
  const std::string text =
      "M83\n;LAYER_CHANGE\n;TYPE:External perimeter\nG1 X0 Y0 Z0.2\nG1 X10 Y0 E1\n"
      "G1 X10 Y10 E1\n";
  Write(gcode, text);
  Write(dir_ / "unknown.json", "{\"colour\": \"tool\"}");
  Write(dir_ / "range.json", "{\"color\": \"gradient:z:#ff0000,#0000ff\", \"step_volume\": -1}");
  struct Case {
    std::string args, expect;
  };
  const Case cases[] = {
      {"--config " + Quote((dir_ / "unknown.json").string()), "unknown key \"colour\""},
      {"--config " + Quote((dir_ / "range.json").string()), "step_volume"},
      {"--config " + Quote((dir_ / "absent.json").string()), "absent.json"},
  };
  for (const Case& c : cases) {
    const auto r =
        RunFusedep("paint --in-place " + c.args + " " + Quote(gcode.string()), testing::Env());
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_NE(r.output.find(c.expect), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    EXPECT_EQ(ReadFile(gcode), text);
    EXPECT_FALSE(fs::exists(gcode.string() + ".bak"));
  }
  const auto r = RunFusedep("paint --color tool " + Quote(gcode.string()), testing::Env());
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("-o DIR is required (or --in-place"), std::string::npos) << r.output;
}

// Cura's plugin hands its script the G-code in pieces; the script paints them through fusedep
// and hands back one piece per layer again.
TEST_F(CliPaintPostProcess, TheCuraScriptPaintsWhatThePluginHandsIt) {
  if (const std::string why = testing::CuraMissing(); !why.empty()) GTEST_SKIP() << why;
  const fs::path gcode = dir_ / "cura.gcode", out = dir_ / "cura-painted.gcode";
  testing::SliceCura({{PaintData("data/models/box.stl"), 0, {}}}, {}, gcode);
  const std::string cmd = "python3 " + Quote(PaintData("tests/data/cura-script/run.py").string()) +
                          " " + Quote(FUSEDEP_BINARY) + " " + Quote(gcode.string()) + " " +
                          Quote(out.string()) + " '' " + Quote((dir_ / "paint.json").string());
  const auto r = testing::RunCommand(cmd);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find(" layers yes"), std::string::npos) << r.output;
  const std::string original = ReadFile(gcode), painted = ReadFile(out);
  EXPECT_NE(painted.find("\n; painted by fusedep "), std::string::npos);
  testing::CheckCorrespondence(testing::RunGcode(original, 5), testing::RunGcode(painted, 5));
  EXPECT_FALSE(fs::exists(dir_ / "cura.gcode.bak"));  // the script's temporaries are gone
}

}  // namespace
}  // namespace fusedep
