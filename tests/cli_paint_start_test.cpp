// The planned start on the demo vase (make paint-demo): with the start purge the first layer is
// painted as well as the layers above it; without it, the first layer carries the print's error
// (the chamber starts at the default mix and one skirt loop is shorter than the nozzle's lag).
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <numeric>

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

constexpr const char* kDemoColor = "gradient:z:#e02020,#f0d020,#2040e0,#20a040,#e02020";

class CliPaintStart : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!testing::HavePrusaSlicer()) return;
    dir_ = new testing::TempDir;
    testing::Slice(PaintData("data/models/demo-vase.stl"), PaintData("data/slicer/prusa-0.4mm.ini"),
                   *dir_ / "demo-vase.gcode");
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override {
    if (!testing::HavePrusaSlicer()) GTEST_SKIP() << "prusa-slicer is not installed";
  }
  static fs::path Gcode() { return *dir_ / "demo-vase.gcode"; }
  // `fusedep paint` of the demo slice with the shipped nozzle; its metrics.
  static nlohmann::json Paint(const fs::path& out, const std::string& options) {
    const auto r =
        RunFusedep("paint " + Quote(Gcode().string()) + " --color " + Quote(kDemoColor) + " -o " +
                       Quote(out.string()) + " " + options,
                   "FUSEDEP_CACHE_DIR=" +
                       Quote((fs::temp_directory_path() / "fusedep-paint-test-cache").string()));
    EXPECT_EQ(r.status, 0) << r.output;
    return nlohmann::json::parse(ReadFile(out / "metrics.json"));
  }
  // Layer 0's visible CIEDE76 and the mean over the layers above it.
  static std::pair<double, double> FirstAndRest(const nlohmann::json& score) {
    const auto& layers = score.at("layer_de76");
    double sum = 0;
    int n = 0;
    for (std::size_t l = 1; l < layers.size(); ++l)
      if (layers[l].is_number()) sum += layers[l].get<double>(), ++n;
    return {layers[0].get<double>(), sum / n};
  }
  static testing::TempDir* dir_;
};
testing::TempDir* CliPaintStart::dir_ = nullptr;

TEST_F(CliPaintStart, DemoVaseFirstLayerIsPaintedLikeTheRest) {
  const fs::path out = *dir_ / "planned";
  const auto m = Paint(out, "--planner optimal");
  const auto& purge = m.at("start_purge");
  // The nozzle guess needs 8 + 5 ln(1e5) = 65.6 mm^3; one skirt loop and the first inner wall
  // hold about 11, so a purge line of the rest was added.
  EXPECT_NEAR(purge["needed_volume_mm3"].get<double>(), 65.565, 1e-3);
  EXPECT_NEAR(purge["added_volume_mm3"].get<double>(),
              purge["needed_volume_mm3"].get<double>() - purge["hidden_volume_mm3"].get<double>(),
              1e-9);
  EXPECT_GT(purge["added_volume_mm3"].get<double>(), 40);
  const auto [first, rest] = FirstAndRest(m);
  EXPECT_LE(first, 2 * rest) << "layer 0 " << first << ", layers above " << rest;

  // The painted file is the slicer's with the purge block inserted: everything else corresponds
  // line for line (non-extruding lines unchanged, moves split on their segments, E kept).
  const std::string painted = ReadFile(out / "painted.gcode");
  const auto b = painted.find("; fusedep start purge:");
  const auto e = painted.find("; fusedep start purge end\n");
  ASSERT_NE(b, std::string::npos);
  ASSERT_NE(e, std::string::npos);
  const std::string block = painted.substr(b, e - b);
  const std::string rest_of_file =
      painted.substr(0, b) + painted.substr(e + std::string("; fusedep start purge end\n").size());
  testing::CheckCorrespondence(testing::RunGcode(ReadFile(Gcode()), 5),
                               testing::RunGcode(rest_of_file, 5));
  // The block lays the added volume (mm of filament x its area), with mix commands in it.
  double deposit = 0;
  // (the slice is in relative E, M83)
  for (const testing::RunMove& mv : testing::RunGcode("M83\n" + block, 5).moves)
    deposit += mv.deposit;
  EXPECT_NEAR(deposit * 2.405281875, purge["added_volume_mm3"].get<double>(), 0.01);
  EXPECT_NE(block.find("\nM165 A"), std::string::npos);
}

TEST_F(CliPaintStart, DemoVaseWithoutThePurgeCarriesItsErrorInTheFirstLayer) {
  const auto m = Paint(*dir_ / "unplanned", "--planner delay --no-start-purge");
  EXPECT_EQ(m.at("start_purge")["added_volume_mm3"].get<double>(), 0);
  EXPECT_EQ(ReadFile(*dir_ / "unplanned" / "painted.gcode").find("start purge"), std::string::npos);
  const auto [first, rest] = FirstAndRest(m);
  // Measured: 13.9 against 0.004 (delay).
  EXPECT_GT(first, 100 * rest) << "layer 0 " << first << ", layers above " << rest;
  EXPECT_GT(first, 5);
}

}  // namespace
}  // namespace fusedep
