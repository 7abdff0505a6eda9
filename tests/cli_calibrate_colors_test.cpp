// `fusedep calibrate swatches` and `fusedep calibrate colors` end to end: the chart's template
// filled with colours "measured" from a known two-constant model, the fit, its outputs and its
// errors; then print, eval and paint with the fitted materials file.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "calib/swatch_chart.h"
#include "calib/swatches_csv.h"
#include "color/delta_e.h"
#include "color/kubelka_munk.h"
#include "image/image.h"
#include "support/painted_gcode.h"
#include "support/run_cli.h"
#include "support/synthetic_swatches.h"
#include "support/temp_dir.h"
#include "util/files.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using testing::Quote;
using testing::RunFusedep;

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void Write(const fs::path& p, const std::string& text) {
  std::ofstream(p, std::ios::binary) << text;
}

class CliCalibrateColors : public ::testing::Test {
 protected:
  void SetUp() override {
    truth_ = std::make_unique<testing::SyntheticTruth>(testing::MakeCmykwTruth(71));
    Write(dir_ / "start.json", truth_->start_json);
  }
  std::string Env() const { return "FUSEDEP_CACHE_DIR=" + Quote((dir_ / "cache").string()); }
  // The chart for the start materials, its template filled in with measured colours.
  fs::path MeasuredChart() {
    const auto r =
        RunFusedep("calibrate swatches --materials " + Quote((dir_ / "start.json").string()) +
                   " -o " + Quote((dir_ / "chart").string()));
    EXPECT_EQ(r.status, 0) << r.output;
    const SwatchSet tmpl = [&] {
      // The template's rows, read with L,a,b set to a placeholder the parser accepts.
      std::string csv = Slurp(dir_ / "chart" / "SWATCHES.csv"), filled;
      std::istringstream in(csv);
      std::string line;
      std::getline(in, line);
      filled = line + "\n";
      while (std::getline(in, line)) filled += "50,0,0" + line.substr(2) + "\n";
      return ParseSwatchCsv(filled, "template", truth_->start);
    }();
    std::vector<std::vector<double>> mixtures;
    for (const Swatch& s : tmpl.swatches) mixtures.push_back(s.fractions);
    const auto measured = testing::MeasureSwatches(truth_->truth, mixtures, 0.3, 3);
    const fs::path p = dir_ / "SWATCHES.csv";
    Write(p, testing::SwatchesCsvText(measured, truth_->start, tmpl.columns));
    return p;
  }
  testing::TempDir dir_;
  std::unique_ptr<testing::SyntheticTruth> truth_;
};

TEST_F(CliCalibrateColors, ChartOutputsMatchEachOther) {
  MeasuredChart();
  const fs::path chart = dir_ / "chart";
  for (const char* f : {"swatches.gcode", "layout.json", "SWATCHES.csv", "preview.png"})
    EXPECT_TRUE(fs::is_regular_file(chart / f)) << f;
  const auto layout = nlohmann::json::parse(Slurp(chart / "layout.json"));
  EXPECT_EQ(layout["swatches"].size(), 45u);
  const std::string csv = Slurp(chart / "SWATCHES.csv");
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "L,a,b,cyan,magenta,yellow,black,white");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 46);
  const Image preview = LoadImage(chart / "preview.png");
  EXPECT_GT(preview.width, 100);
  // Bad options are errors with nothing written.
  const auto r = RunFusedep("calibrate swatches --size 80 -o " + Quote((dir_ / "big").string()));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("does not fit"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "big" / "swatches.gcode"));
}

TEST_F(CliCalibrateColors, FitsCrossValidatesPredictsAndReports) {
  const fs::path swatches = MeasuredChart();
  const auto test_rows = testing::MeasureSwatches(
      truth_->truth, testing::RandomMixtures(truth_->truth.size(), 20, 5), 0.3, 6);
  // The test file's columns are reordered and quoted, with CRLF line ends.
  std::string test_csv = "L,a,b,\"white\",black,yellow,magenta,cyan\r\n";
  for (const Swatch& s : test_rows) {
    test_csv += fmt::format("{:.3f},{:.3f},{:.3f}", s.lab[0], s.lab[1], s.lab[2]);
    for (int i = 4; i >= 0; --i) test_csv += fmt::format(",{:.6g}", s.fractions[i]);
    test_csv += "\r\n";
  }
  Write(dir_ / "test.csv", test_csv);
  const fs::path fitted = dir_ / "fit" / "fitted.json";
  const auto r =
      RunFusedep("calibrate colors " + Quote(swatches.string()) + " --materials " +
                 Quote((dir_ / "start.json").string()) + " -o " + Quote(fitted.string()) +
                 " --folds 5 --test " + Quote((dir_ / "test.csv").string()) + " --report " +
                 Quote((dir_ / "report").string()));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("fitted, 5-fold cross-validated"), std::string::npos) << r.output;
  const Materials m = LoadMaterials(fitted);
  const auto doc = nlohmann::json::parse(Slurp(fitted));
  const auto& cv = doc["calibration"]["cross_validation"];
  EXPECT_LT(cv["fitted"]["median"].get<double>(), 1.0);
  EXPECT_LT(cv["fitted"]["median"].get<double>(), 0.5 * cv["start"]["median"].get<double>());
  EXPECT_EQ(doc["calibration"]["swatches_hash"].get<std::string>(),
            fmt::format("{:016x}", Fnv1a64(Slurp(swatches))));
  // predictions.csv: each test row as given, then the prediction and its DeltaE2000.
  const SwatchSet test = ParseSwatchCsv(test_csv, "test", m);
  const std::vector<CsvRecord> rows =
      ParseCsvRecords(Slurp(dir_ / "fit" / "predictions.csv"), "predictions");
  ASSERT_EQ(rows.size(), 21u);
  EXPECT_EQ(rows[0].fields,
            (std::vector<std::string>{"L", "a", "b", "white", "black", "yellow", "magenta", "cyan",
                                      "predicted_L", "predicted_a", "predicted_b", "de2000"}));
  const KubelkaMunk km(m);
  std::vector<double> de;
  for (std::size_t k = 0; k < test.swatches.size(); ++k) {
    const auto& f = rows[k + 1].fields;
    ASSERT_EQ(f.size(), 12u);
    for (int c = 0; c < 8; ++c) EXPECT_EQ(f[c], test.records[k].fields[c]);
    const color::Vec3<double> lab = km.Lab(test.swatches[k].fractions.data());
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(std::stod(f[8 + c]), lab[c], 1e-3);
    EXPECT_NEAR(std::stod(f[11]), color::DeltaE2000(lab, test.swatches[k].lab), 1e-3);
    de.push_back(std::stod(f[11]));
  }
  std::sort(de.begin(), de.end());
  EXPECT_LT(de[de.size() / 2], 1.0);  // held-out swatches the fit never saw
  for (const char* f : {"report.json", "cross-validation.svg", "swatches.png"})
    EXPECT_TRUE(fs::is_regular_file(dir_ / "report" / f)) << f;
  EXPECT_EQ(nlohmann::json::parse(Slurp(dir_ / "report" / "report.json"))["per_swatch"].size(),
            45u);
}

// A two-input chart: the default one (sixteenths, 17 swatches) is determined; at quarters (5
// swatches for 9 parameters) the fit cross-validates worse than its start and is refused unless
// asked for.
TEST_F(CliCalibrateColors, RefusesAFitWorseThanItsStartUnlessAsked) {
  const Materials def = LoadMaterials(DefaultMaterialsPath());
  const testing::SyntheticTruth t = testing::MakeSyntheticTruth(
      {"cyan", "magenta"}, {def.items[0].reflectance, def.items[1].reflectance}, 1);
  Write(dir_ / "two.json", t.start_json);
  auto r = RunFusedep("calibrate swatches --materials " + Quote((dir_ / "two.json").string()) +
                      " -o " + Quote((dir_ / "chart").string()));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("pairs in 16 levels (1/16 steps); 17 swatches for the fit's 9 "
                          "parameters (2 materials)"),
            std::string::npos)
      << r.output;
  EXPECT_EQ(r.output.find("warning"), std::string::npos) << r.output;
  EXPECT_EQ(nlohmann::json::parse(Slurp(dir_ / "chart" / "layout.json"))["swatches"].size(), 17u);

  // Measured at quarters (ChartMixtures(2, true, 4): seed 1 cross-validates at mean 13.7
  // against 4.6 for the start, calib_colors_test).
  const fs::path quarters = dir_ / "quarters.csv";
  Write(quarters, testing::SwatchesCsvText(
                      testing::MeasureSwatches(t.truth, ChartMixtures(2, true, 4), 0.3, 101),
                      t.start, {"cyan", "magenta"}));
  auto fit = [&](const std::string& extra) {
    return RunFusedep("calibrate colors " + Quote(quarters.string()) + " --materials " +
                      Quote((dir_ / "two.json").string()) + " -o " +
                      Quote((dir_ / "fit" / "two-fitted.json").string()) + extra);
  };
  r = fit(" --report " + Quote((dir_ / "fit" / "report").string()));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("fusedep: error: the fit cross-validates worse than its start"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("5 swatches are too few for 9 parameters"), std::string::npos);
  EXPECT_NE(r.output.find("--accept-worse"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir_ / "fit" / "two-fitted.json"));
  EXPECT_FALSE(fs::exists(dir_ / "fit" / "report" / "report.json"));
  r = fit(" --accept-worse");
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("warning: written as asked"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(dir_ / "fit" / "two-fitted.json"));
}

TEST_F(CliCalibrateColors, BadSwatchFilesNameTheRowAndWriteNothing) {
  const std::string head = "L,a,b,cyan,magenta\n50,0,0,1,0\n";
  // (Every error of the format is checked in calib_colors_test; these are the command's paths.)
  const struct {
    std::string csv, message;
  } cases[] = {
      {head + "40,1,2,0.5,0.4\n", "row 2 (line 3): the fractions sum to 0.9, not 1"},
      {"L,a,b,cyan,teal\n50,0,0,1,0\n", "column 5 'teal': unknown material"},
  };
  for (const auto& c : cases) {
    Write(dir_ / "bad.csv", c.csv);
    const auto r = RunFusedep("calibrate colors " + Quote((dir_ / "bad.csv").string()) +
                              " --materials " + Quote((dir_ / "start.json").string()) + " -o " +
                              Quote((dir_ / "out" / "fitted.json").string()) +
                              " --folds 2 --report " + Quote((dir_ / "out" / "report").string()));
    EXPECT_EQ(r.status, 1) << c.csv << r.output;
    EXPECT_NE(r.output.find("fusedep: error: "), std::string::npos) << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << r.output;
    EXPECT_FALSE(fs::exists(dir_ / "out" / "fitted.json"));
    EXPECT_FALSE(fs::exists(dir_ / "out" / "report" / "report.json"));
  }
  // A bad test file is refused before any fitting, too.
  Write(dir_ / "bad.csv", "L,a,b,cyan,magenta\n50,0,0,1,0\n40,0,0,0.5,0.5\n45,0,0,0.25,0.75\n");
  Write(dir_ / "badtest.csv", "L,a,b,cyan\n50,0,0,0.5\n");
  const auto r = RunFusedep("calibrate colors " + Quote((dir_ / "bad.csv").string()) +
                            " --materials " + Quote((dir_ / "start.json").string()) + " -o " +
                            Quote((dir_ / "out" / "fitted.json").string()) + " --folds 2 --test " +
                            Quote((dir_ / "badtest.csv").string()));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("badtest.csv: row 1 (line 2): the fractions sum to 0.5"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "out" / "fitted.json"));
}

// The fitted file drives print, eval and paint unchanged.
TEST_F(CliCalibrateColors, PrintEvalAndPaintRunWithTheFittedFile) {
  const fs::path swatches = MeasuredChart();
  const fs::path fitted = dir_ / "fitted.json";
  ASSERT_EQ(RunFusedep("calibrate colors " + Quote(swatches.string()) + " --materials " +
                       Quote((dir_ / "start.json").string()) + " -o " + Quote(fitted.string()))
                .status,
            0);
  const std::string samples = std::string(FUSEDEP_SOURCE_DIR) + "/data/samples/";
  const std::string common = " --materials " + Quote(fitted.string()) + " --lut-grid 9 ";
  auto r =
      RunFusedep("print " + Quote(samples + "coffee.png") + " -o " +
                     Quote((dir_ / "print").string()) + common + "--width 16 --controller optimal",
                 Env());
  ASSERT_EQ(r.status, 0) << r.output;
  const auto metrics = nlohmann::json::parse(Slurp(dir_ / "print" / "metrics.json"));
  EXPECT_GT(metrics["psnr"].get<double>(), 15.0);
  EXPECT_NE(Slurp(dir_ / "print" / "print.gcode").find("M165 A"), std::string::npos);
  fs::create_directories(dir_ / "images");
  fs::copy_file(samples + "chelsea.png", dir_ / "images" / "chelsea.png");
  r = RunFusedep("eval --images " + Quote((dir_ / "images").string()) +
                     " --controllers delay,optimal -o " + Quote((dir_ / "eval").string()) + common +
                     "--width 16",
                 Env());
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(fs::is_regular_file(dir_ / "eval" / "results.json"));
  if (!testing::HavePrusaSlicer()) GTEST_SKIP() << "prusa-slicer is not installed: paint untested";
  const fs::path gcode = dir_ / "box.gcode";
  testing::Slice(testing::PaintData("data/models/box.stl"),
                 testing::PaintData("data/slicer/prusa-0.4mm.ini"), gcode);
  r = RunFusedep("paint " + Quote(gcode.string()) + " --color 'gradient:z:#e02020,#2040e0' -o " +
                     Quote((dir_ / "paint").string()) + common + "--planner delay --nozzle " +
                     Quote(testing::PaintData("tests/data/paint/small-nozzle.json").string()),
                 Env());
  ASSERT_EQ(r.status, 0) << r.output;
  const auto paint = nlohmann::json::parse(Slurp(dir_ / "paint" / "metrics.json"));
  EXPECT_TRUE(paint["de2000_mean"].is_number());
  EXPECT_NE(Slurp(dir_ / "paint" / "painted.gcode").find("M165 A"), std::string::npos);
}

}  // namespace
}  // namespace fusedep
