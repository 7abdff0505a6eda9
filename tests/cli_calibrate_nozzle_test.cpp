// fusedep calibrate plate | render | fit end to end: the files each writes, the fitted nozzle
// file loaded as paint loads it, and bad scans (exit 1, one line, no output files).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "image/image.h"
#include "paint/nozzle_units.h"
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

class CliCalibrateNozzle : public ::testing::Test {
 protected:
  // A small plate: three pairs, lags up to 20 mm^3.
  void SetUp() override {
    const auto r = RunFusedep(
        "calibrate plate --pairs cyan:magenta,yellow:black,black:white "
        "--bead-width 1 --layer-height 0.4 --lag-volume 20 --row-length 60 "
        "-o " +
        Quote((dir_ / "plate").string()));
    ASSERT_EQ(r.status, 0) << r.output;
    layout_ = (dir_ / "plate" / "layout.json").string();
  }
  // Renders the plate with a nozzle of these volumes at 150 dpi into `scan`.
  void Render(double dead, double mixing, const fs::path& scan) {
    const fs::path nozzle = dir_ / "truth.json";
    std::ofstream(nozzle) << nlohmann::json{{"dead_volume", dead}, {"mixing_volume", mixing}};
    const auto r = RunFusedep("calibrate render --layout " + Quote(layout_) + " --nozzle " +
                              Quote(nozzle.string()) + " --dpi 150 -o " + Quote(scan.string()));
    ASSERT_EQ(r.status, 0) << r.output;
  }
  // `fusedep calibrate fit SCAN` into dir/out: must fail with one line naming `what`, and leave
  // no output file.
  void ExpectFitError(const fs::path& scan, const std::string& layout, const std::string& what) {
    const fs::path out = dir_ / "bad" / "nozzle.json", report = dir_ / "bad" / "report";
    const auto r =
        RunFusedep("calibrate fit " + Quote(scan.string()) + " --layout " + Quote(layout) + " -o " +
                   Quote(out.string()) + " --report " + Quote(report.string()));
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_NE(r.output.find("fusedep: error: "), std::string::npos) << r.output;
    EXPECT_NE(r.output.find(what), std::string::npos) << r.output;
    const std::string error = r.output.substr(r.output.find("fusedep: error: "));
    EXPECT_EQ(error.find('\n'), error.size() - 1) << r.output;
    EXPECT_FALSE(fs::exists(out));
    EXPECT_FALSE(fs::exists(report / "fit.svg"));
  }
  testing::TempDir dir_;
  std::string layout_;
};

TEST_F(CliCalibrateNozzle, PlateRenderFitRoundTrip) {
  for (const char* f : {"plate.gcode", "layout.json", "preview.png"})
    EXPECT_TRUE(fs::is_regular_file(dir_ / "plate" / f)) << f;
  const std::string gcode = ReadFile(dir_ / "plate" / "plate.gcode");
  EXPECT_NE(gcode.find("; --- line 3: black -> white -> black ---"), std::string::npos);
  EXPECT_NE(gcode.find("M165 A1 B0 C0 D0 H0"), std::string::npos);  // the printer file's m165
  const fs::path scan = dir_ / "scan.png";
  Render(6.0, 2.0, scan);
  const fs::path out = dir_ / "fitted.json", report = dir_ / "report";
  const auto r =
      RunFusedep("calibrate fit " + Quote(scan.string()) + " --layout " + Quote(layout_) + " -o " +
                 Quote(out.string()) + " --report " + Quote(report.string()));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("exponential fits better"), std::string::npos) << r.output;
  const VolumeNozzle n = LoadVolumeNozzle(out.string());  // as paint reads it
  // Within 5 % on a clean render (calib_nozzle_test holds degraded scans to 10 %).
  EXPECT_NEAR(n.dead_volume, 6.0, 0.3);
  EXPECT_NEAR(n.mixing_volume, 2.0, 0.1);
  const auto j = nlohmann::json::parse(ReadFile(out));
  EXPECT_EQ(j["provenance"]["scan"], "scan.png");
  EXPECT_EQ(j["provenance"]["scan_fnv1a64"].get<std::string>().size(), 16u);
  EXPECT_GT(j["provenance"]["fit"]["exponential"]["dead_volume"]["sigma"].get<double>(), 0);
  for (const char* f : {"fit.svg", "fit.json", "registration.png"})
    EXPECT_TRUE(fs::is_regular_file(report / f)) << f;
  EXPECT_NE(ReadFile(report / "fit.svg").find("<polyline"), std::string::npos);
}

TEST_F(CliCalibrateNozzle, RrfPlateSetsTheMixWithM567) {
  const auto r = RunFusedep("calibrate plate --flavor rrf --pairs cyan:white --lag-volume 10 -o " +
                            Quote((dir_ / "rrf").string()));
  ASSERT_EQ(r.status, 0) << r.output;
  const std::string gcode = ReadFile(dir_ / "rrf" / "plate.gcode");
  EXPECT_NE(gcode.find("M567 P0 E1:0:0:0:0"), std::string::npos);
  EXPECT_EQ(gcode.find("M165"), std::string::npos);
}

TEST_F(CliCalibrateNozzle, UnreadableOrUnregistrableScansAreOneLineErrors) {
  const fs::path garbage = dir_ / "garbage.png";
  std::ofstream(garbage) << "not an image at all";
  ExpectFitError(garbage, layout_, "garbage.png");
  // A plain grey picture: no markers.
  const fs::path grey = dir_ / "grey.png";
  Image g;
  g.width = 300;
  g.height = 200;
  g.rgb.assign(g.Pixels() * 3, 128);
  SavePng(grey, g);
  ExpectFitError(grey, layout_, "found 0 of the plate's 4 markers");
  // A scan of another plate (other row length: the markers elsewhere) against this layout.
  const auto other = RunFusedep(
      "calibrate plate --pairs cyan:magenta,yellow:black,black:white --bead-width 1 "
      "--layer-height 0.4 --lag-volume 20 --row-length 80 -o " +
      Quote((dir_ / "other").string()));
  ASSERT_EQ(other.status, 0) << other.output;
  const fs::path scan = dir_ / "other.png";
  const auto r =
      RunFusedep("calibrate render --layout " + Quote((dir_ / "other" / "layout.json").string()) +
                 " --dpi 150 -o " + Quote(scan.string()));
  ASSERT_EQ(r.status, 0) << r.output;
  ExpectFitError(scan, layout_, "do not fit the layout");
  // Not a layout.
  ExpectFitError(scan, PaintData("data/nozzles/default.json").string(), "not a nozzle test plate");
}

TEST_F(CliCalibrateNozzle, BadPlateOptionsAreErrors) {
  const auto r = RunFusedep("calibrate plate --pairs cyan:teal -o " + Quote((dir_ / "x").string()));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("cyan:teal"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "x" / "plate.gcode"));
  const auto big =
      RunFusedep("calibrate plate --lag-volume 2000 -o " + Quote((dir_ / "y").string()));
  EXPECT_EQ(big.status, 1) << big.output;
  EXPECT_NE(big.output.find("larger than the bed"), std::string::npos) << big.output;
}

}  // namespace
}  // namespace fusedep

namespace fusedep {
namespace {

// `print --nozzle FILE` takes the volumes at the printer's pixel (0.4 x 0.4 x 0.2 mm = 0.032
// mm^3): the volumes of the paper's xi 0.6 and delay 5 print as --xi 0.6 --delay 5 does.
TEST(CliPrintNozzleFile, VolumesAtThePixelAreTheStepNozzle) {
  testing::TempDir dir;
  const double pixel = 0.4 * 0.4 * 0.2;
  const fs::path nozzle = dir / "paper.json";
  std::ofstream(nozzle) << std::setprecision(17)
                        << nlohmann::json{{"dead_volume", 5 * pixel},
                                          {"mixing_volume", -pixel / std::log(1 - 0.6)}};
  const std::string image = Quote(PaintData("data/samples/astronaut.png").string());
  // The gamut table cache that cli_paint_test shares too (keyed by the materials' hash).
  const std::string env = "FUSEDEP_CACHE_DIR=" +
                          Quote((fs::temp_directory_path() / "fusedep-paint-test-cache").string());
  const auto a = RunFusedep("print " + image + " --width 20 --controller delay --nozzle " +
                                Quote(nozzle.string()) + " -o " + Quote((dir / "a").string()),
                            env);
  ASSERT_EQ(a.status, 0) << a.output;
  const auto b =
      RunFusedep("print " + image + " --width 20 --controller delay --xi 0.6 --delay 5 -o " +
                     Quote((dir / "b").string()),
                 env);
  ASSERT_EQ(b.status, 0) << b.output;
  const auto ja = nlohmann::json::parse(ReadFile(dir / "a" / "metrics.json"));
  const auto jb = nlohmann::json::parse(ReadFile(dir / "b" / "metrics.json"));
  EXPECT_NEAR(ja["psnr"].get<double>(), jb["psnr"].get<double>(), 1e-9);
  EXPECT_EQ(ReadFile(dir / "a" / "feedrates.csv"), ReadFile(dir / "b" / "feedrates.csv"));
  const auto both = RunFusedep("print " + image + " --nozzle " + Quote(nozzle.string()) +
                                   " --xi 0.5 -o " + Quote((dir / "c").string()),
                               env);
  EXPECT_EQ(both.status, 1) << both.output;
}

}  // namespace
}  // namespace fusedep
