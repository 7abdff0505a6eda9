// Printing and painting with each shipped printer profile by name (`--printer a20m`): the
// profile's materials are used, the G-code is in its dialect and reads back with one mix
// channel per input; `fusedep printers` lists them; --marlin-mixing, and a materials file that
// does not fit the hotend's inputs.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "print/printer.h"
#include "support/gcode_reader.h"
#include "support/painted_gcode.h"
#include "support/printer_profiles.h"
#include "support/run_cli.h"
#include "support/temp_dir.h"
#include "util/files.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using testing::PaintData;
using testing::ProfileNames;
using testing::ProfileTestName;
using testing::Quote;
using testing::RunFusedep;

class CliProfile : public ::testing::TestWithParam<std::string> {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir;
    if (testing::HavePrusaSlicer())
      testing::Slice(PaintData("data/models/box.stl"), PaintData("data/slicer/prusa-0.4mm.ini"),
                     *dir_ / "box.gcode");
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static std::string Env() {
    return "FUSEDEP_CACHE_DIR=" +
           Quote((fs::temp_directory_path() / "fusedep-profile-test-cache").string());
  }
  static testing::TempDir* dir_;
};
testing::TempDir* CliProfile::dir_ = nullptr;

// The painted file without its start purge block (the rest corresponds to the slicer's file).
std::string WithoutPurge(const std::string& painted) {
  const auto b = painted.find("; fusedep start purge:");
  if (b == std::string::npos) return painted;
  const std::string end = "; fusedep start purge end\n";
  const auto e = painted.find(end, b);
  return painted.substr(0, b) + painted.substr(e + end.size());
}

TEST_P(CliProfile, PrintsAndPaintsByName) {
  const PrinterDescription p = LoadPrinterByName(GetParam());
  const int n = p.inputs > 0 ? p.inputs : 5;
  const fs::path out = *dir_ / ("print-" + GetParam());
  auto r = RunFusedep("print " + Quote(PaintData("data/samples/coffee.png").string()) +
                          " --width 12 --controller delay --lut-grid 9 --printer " + GetParam() +
                          " -o " + Quote(out.string()),
                      Env());
  ASSERT_EQ(r.status, 0) << r.output;
  const auto m = nlohmann::json::parse(ReadFile(out / "metrics.json"));
  EXPECT_EQ(fs::path(m["printer"]["file"].get<std::string>()), p.file);
  EXPECT_EQ(m["materials"]["names"].size(), static_cast<std::size_t>(n));
  const std::string gcode = ReadFile(out / "print.gcode");
  const testing::ParsedProgram prog = testing::InterpretGcode(gcode, n);
  ASSERT_FALSE(prog.moves.empty());
  for (const testing::ParsedMove& mv : prog.moves) {
    double s = 0;
    for (double v : mv.mix) s += v;
    ASSERT_NEAR(s, 1.0, 1e-9);  // a mix in force, normalised, on every extruding move
  }
  // The image's own mix commands in the profile's dialect (the start code has its purge mix).
  const std::string image = gcode.substr(gcode.find("; --- image"));
  const bool rrf = p.flavor == GcodeFlavor::kRrf;
  const char* dialect = rrf                                      ? "\nM567 P"
                        : p.marlin_mixing == MarlinMixing::kM163 ? "\nM163 S0 P"
                                                                 : "\nM165 A";
  EXPECT_NE(image.find(dialect), std::string::npos) << dialect;

  if (!testing::HavePrusaSlicer()) return;
  const fs::path painted = *dir_ / ("paint-" + GetParam());
  r = RunFusedep("paint " + Quote((*dir_ / "box.gcode").string()) +
                     " --color 'gradient:z:#e02020,#2040e0' --planner delay --lut-grid 9 "
                     "--printer " +
                     GetParam() + " -o " + Quote(painted.string()),
                 Env());
  ASSERT_EQ(r.status, 0) << r.output;
  const std::string text = ReadFile(painted / "painted.gcode");
  const testing::RunProgram run =
      testing::RunGcode(WithoutPurge(text), static_cast<std::size_t>(n));
  testing::CheckCorrespondence(testing::RunGcode(ReadFile(*dir_ / "box.gcode"), n), run);
  int mixed = 0;
  for (const testing::RunMove& mv : run.moves)
    if (mv.deposit > 0 && !mv.mix.empty()) {
      ++mixed;
      EXPECT_EQ(mv.mix.size(), static_cast<std::size_t>(n));
    }
  EXPECT_GT(mixed, 0);
  const auto pm = nlohmann::json::parse(ReadFile(painted / "metrics.json"));
  EXPECT_EQ(pm["filament_mm"].size(), static_cast<std::size_t>(n));
}

INSTANTIATE_TEST_SUITE_P(Shipped, CliProfile, ::testing::ValuesIn(ProfileNames()), ProfileTestName);

TEST(CliPrinters, ListsTheProfilesAndRefusesWhatDoesNotFit) {
  auto r = RunFusedep("printers");
  ASSERT_EQ(r.status, 0) << r.output;
  for (const std::string& name : ProfileNames())
    EXPECT_NE(r.output.find("\n" + name + " "), std::string::npos) << name << r.output;
  EXPECT_NE(r.output.find("Marlin M163/M164 S0, percent"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("RepRapFirmware M567 P0"), std::string::npos) << r.output;

  testing::TempDir dir;
  // A name that is no profile, and five materials for a two-input hotend: one line, exit 1.
  for (const auto& [args, expect] : std::vector<std::pair<std::string, std::string>>{
           {"--printer a21m", "printer 'a21m': no such file, and no printer profile"},
           {"--printer a20m --materials " +
                Quote(PaintData("data/materials/cmykw-pla.json").string()),
            "has 5 materials, but the printer 'Geeetech A20M"}}) {
    r = RunFusedep("print " + Quote(PaintData("data/samples/coffee.png").string()) + " --width 8 " +
                   args + " -o " + Quote((dir / "bad").string()));
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_NE(r.output.find(expect), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    EXPECT_FALSE(fs::exists(dir / "bad" / "print.gcode"));
  }
  // --marlin-mixing overrides the profile's M163.
  r = RunFusedep("print " + Quote(PaintData("data/samples/coffee.png").string()) +
                     " --width 8 --controller naive --lut-grid 9 --printer a10t --marlin-mixing "
                     "m165 -o " +
                     Quote((dir / "m165").string()),
                 "FUSEDEP_CACHE_DIR=" + Quote((dir / "cache").string()));
  ASSERT_EQ(r.status, 0) << r.output;
  const std::string gcode = ReadFile(dir / "m165" / "print.gcode");
  const std::string image = gcode.substr(gcode.find("; --- image"));
  EXPECT_NE(image.find("\nM165 A"), std::string::npos);
  EXPECT_EQ(image.find("\nM16"), image.find("\nM165 A"));  // no M163/M164 in the image
}

}  // namespace
}  // namespace fusedep
