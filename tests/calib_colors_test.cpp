// The colour calibration: the fit against swatches of a known two-constant model, the swatch
// CSV's reading and its errors, and the swatch chart's G-code read back as firmware runs it.
#include <gtest/gtest.h>

#include <algorithm>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>

#include "calib/color_fit.h"
#include "calib/swatch_chart.h"
#include "calib/swatches_csv.h"
#include "color/delta_e.h"
#include "print/printer.h"
#include "support/gcode_reader.h"
#include "support/synthetic_swatches.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep {
namespace {

using testing::MakeCmykwTruth;
using testing::MeasureSwatches;
using testing::RandomMixtures;

double Median(std::vector<double> v) { return Summarize(std::move(v)).median; }

// The chart's mixtures measured with sigma 0.3 in Lab; held-out random mixtures too.
TEST(ColorFit, RecoversHeldOutSwatchesOfAKnownTwoConstantModel) {
  for (std::uint64_t seed : {11u, 12u}) {
    const testing::SyntheticTruth t = MakeCmykwTruth(seed);
    const std::vector<Swatch> train =
        MeasureSwatches(t.truth, ChartMixtures(t.truth.size(), true), 0.3, seed + 100);
    const ColorFit fit = FitMaterials(t.start, train, {});
    // Held out: mixtures the fit never saw, measured with the same noise, and noise-free.
    const std::vector<std::vector<double>> mixtures = RandomMixtures(t.truth.size(), 60, seed);
    const std::vector<Swatch> held = MeasureSwatches(t.truth, mixtures, 0.3, seed + 200);
    const std::vector<Swatch> exact = MeasureSwatches(t.truth, mixtures, 0.0, 0);
    const double fitted = Median(SwatchErrors(fit.fitted, held));
    const double start = Median(SwatchErrors(t.start, held));
    EXPECT_LT(fitted, 1.0) << "seed " << seed;
    EXPECT_LT(fitted, 0.5 * start) << "seed " << seed << ", start " << start;
    EXPECT_LT(Median(SwatchErrors(fit.fitted, exact)), 0.5) << "seed " << seed;
    // The scale is fixed by the reference's scattering, which keeps its start value.
    ASSERT_GE(fit.reference, 0);
    EXPECT_EQ(t.start.items[fit.reference].name, "white");
    for (int c = 0; c < 3; ++c)
      EXPECT_DOUBLE_EQ(fit.fitted.items[fit.reference].scattering[c],
                       t.start.items[fit.reference].scattering[c]);
  }
}

TEST(ColorFit, CrossValidationBeatsTheStartAndIsDeterministic) {
  const testing::SyntheticTruth t = MakeCmykwTruth(21);
  const std::vector<Swatch> sw =
      MeasureSwatches(t.truth, ChartMixtures(t.truth.size(), true), 0.3, 5);
  const CrossValidation cv = CrossValidate(t.start, sw, 5, 7, {});
  EXPECT_EQ(cv.fitted_de.size(), sw.size());
  EXPECT_LT(cv.fitted.median, 1.0);
  EXPECT_LT(cv.fitted.median, 0.5 * cv.start.median);
  EXPECT_LE(cv.fitted.median, cv.fitted.p95);
  // Every fold is used and each holds about a fifth of the swatches.
  for (int f = 0; f < 5; ++f) {
    const auto n = std::count(cv.fold.begin(), cv.fold.end(), f);
    EXPECT_GE(n, 9);
    EXPECT_LE(n, 9);
  }
  // The start's errors are its own predictions, independent of the folds.
  EXPECT_EQ(cv.start_de, SwatchErrors(t.start, sw));
  const CrossValidation again = CrossValidate(t.start, sw, 5, 7, {});
  EXPECT_EQ(again.fold, cv.fold);
  EXPECT_EQ(again.fitted_de, cv.fitted_de);
  EXPECT_THROW(CrossValidate(t.start, sw, 1, 7, {}), Error);
  EXPECT_THROW(CrossValidate(t.start, sw, 46, 7, {}), Error);
}

// A grossly mismeasured swatch moves the robust fit less than the plain least-squares one.
TEST(ColorFit, RobustLossResistsAMismeasuredSwatch) {
  const testing::SyntheticTruth t = MakeCmykwTruth(31);
  std::vector<Swatch> sw = MeasureSwatches(t.truth, ChartMixtures(t.truth.size(), true), 0.3, 9);
  sw[20].lab[0] += 25;  // a reading of the wrong square
  sw[33].lab[1] -= 30;
  const std::vector<Swatch> exact =
      MeasureSwatches(t.truth, RandomMixtures(t.truth.size(), 60, 4), 0.0, 0);
  ColorFitOptions plain;
  plain.loss = "none";
  const double robust = Median(SwatchErrors(FitMaterials(t.start, sw, {}).fitted, exact));
  const double squares = Median(SwatchErrors(FitMaterials(t.start, sw, plain).fitted, exact));
  EXPECT_LT(robust, squares);
  EXPECT_LT(robust, 1.0);
}

// Materials outside the swatches keep their start values; a subset still fits.
TEST(ColorFit, MaterialsInNoSwatchKeepTheirStart) {
  const testing::SyntheticTruth t = MakeCmykwTruth(41);
  std::vector<std::vector<double>> mixtures;
  for (const std::vector<double>& m : ChartMixtures(t.truth.size(), true))
    if (m[3] == 0) mixtures.push_back(m);  // no black
  const ColorFit fit = FitMaterials(t.start, MeasureSwatches(t.truth, mixtures, 0.3, 2), {});
  EXPECT_FALSE(fit.was_fitted[3]);
  EXPECT_TRUE(fit.was_fitted[0]);
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(fit.fitted.items[3].reflectance[c], t.start.items[3].reflectance[c]);
    EXPECT_EQ(fit.fitted.items[3].scattering[c], t.start.items[3].scattering[c]);
  }
}

// The loader's limit of materials (8), each alone, in pairs and in triples: 148 swatches.
TEST(ColorFit, FitsAsManyMaterialsAsTheLoaderTakes) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0.03, 0.9);
  std::vector<std::string> names;
  std::vector<color::Vec3<double>> base;
  for (int i = 0; i < kMaxMaterials; ++i) {
    names.push_back("m" + std::to_string(i));
    base.push_back({u(rng), u(rng), u(rng)});
  }
  const testing::SyntheticTruth t = testing::MakeSyntheticTruth(names, base, 4);
  const std::vector<Swatch> train =
      MeasureSwatches(t.truth, ChartMixtures(kMaxMaterials, true), 0.3, 5);
  const ColorFit fit = FitMaterials(t.start, train, {});
  const std::vector<Swatch> held =
      MeasureSwatches(t.truth, RandomMixtures(kMaxMaterials, 60, 6), 0.3, 7);
  const double fitted = Median(SwatchErrors(fit.fitted, held));
  EXPECT_LT(fitted, 1.0);
  EXPECT_LT(fitted, 0.5 * Median(SwatchErrors(t.start, held)));
}

// The fitted file loads back as the materials the fit found, with its provenance.
TEST(ColorFit, FittedFileLoadsBackWithProvenance) {
  const testing::SyntheticTruth t = MakeCmykwTruth(51);
  const std::vector<Swatch> sw =
      MeasureSwatches(t.truth, ChartMixtures(t.truth.size(), true), 0.3, 3);
  const std::string csv = testing::SwatchesCsvText(sw, t.start, t.start.Names());
  const SwatchSet set = ParseSwatchCsv(csv, "SWATCHES.csv", t.start);
  const ColorFit fit = FitMaterials(t.start, set.swatches, {});
  const nlohmann::json figures = {{"cross_validation", {{"fitted", {{"median", 0.5}}}}}};
  const std::string text = FittedMaterialsJson(fit, t.start, set, figures, nullptr);
  const Materials back = ParseMaterials(text, "fitted.json");
  ASSERT_EQ(back.size(), t.start.size());
  const KubelkaMunk a(fit.fitted), b(back);
  for (const Swatch& s : sw) {
    const color::Vec3<double> la = a.Lab(s.fractions.data()), lb = b.Lab(s.fractions.data());
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(la[c], lb[c], 1e-9);
  }
  EXPECT_NE(back.provenance.find(fmt::format("{:016x}", set.hash)), std::string::npos);
  EXPECT_NE(back.provenance.find("SWATCHES.csv"), std::string::npos);
  const nlohmann::json doc = nlohmann::json::parse(text);
  EXPECT_EQ(doc["calibration"], figures);
}

TEST(Summarize, QuantilesOfKnownValues) {
  const ErrorSummary s = Summarize({5, 1, 3, 2, 4});
  EXPECT_DOUBLE_EQ(s.median, 3);
  EXPECT_DOUBLE_EQ(s.mean, 3);
  EXPECT_DOUBLE_EQ(s.p95, 4.8);  // 0.95 * 4 = 3.8: between the 4th and 5th order statistics
  EXPECT_DOUBLE_EQ(s.max, 5);
  EXPECT_EQ(s.count, 5);
}

// ---- SWATCHES.csv ----

Materials Cmy() {
  return SubsetMaterials(LoadMaterials(DefaultMaterialsPath()), {"cyan", "magenta", "yellow"});
}

std::string ErrorOf(const std::string& csv) {
  try {
    ParseSwatchCsv(csv, "S.csv", Cmy());
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(SwatchCsv, ReadsQuotedFieldsCrlfBomAndReorderedSubsets) {
  const std::string csv =
      "\xEF\xBB\xBFL,a,b,\"yellow\",cyan\r\n50, 10 ,-5,0.25,0.75\r\n\r\n\"60\",1,2,1,0\r\n";
  const SwatchSet set = ParseSwatchCsv(csv, "S.csv", Cmy());
  ASSERT_EQ(set.swatches.size(), 2u);
  EXPECT_EQ(set.columns, (std::vector<std::string>{"yellow", "cyan"}));
  EXPECT_EQ(set.swatches[0].fractions, (std::vector<double>{0.75, 0, 0.25}));
  EXPECT_EQ(set.swatches[0].lab, (color::Vec3<double>{50, 10, -5}));
  EXPECT_EQ(set.swatches[1].fractions, (std::vector<double>{0, 0, 1}));
  EXPECT_EQ(set.swatches[1].row, 2);
  EXPECT_EQ(set.swatches[1].line, 4);
}

TEST(SwatchCsv, CsvRecordsFollowRfc4180) {
  const auto r = ParseCsvRecords("a,\"b,\"\"c\"\"\",\"x\ny\"\nlast", "t");
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[0].fields, (std::vector<std::string>{"a", "b,\"c\"", "x\ny"}));
  EXPECT_EQ(r[1].fields, (std::vector<std::string>{"last"}));
  EXPECT_EQ(r[1].line, 3);
  EXPECT_EQ(ParseCsvRecords(CsvField("p,\"q\"") + "\n", "t")[0].fields[0], "p,\"q\"");
  EXPECT_THROW(ParseCsvRecords("a,\"b\n", "t"), Error);
  EXPECT_THROW(ParseCsvRecords("a,\"b\"c\n", "t"), Error);
}

TEST(SwatchCsv, ErrorsNameTheRowAndColumn) {
  const std::string h = "L,a,b,cyan,magenta\n";
  EXPECT_NE(ErrorOf("L,a,b,cyan,orange\n50,0,0,1,0\n").find("column 5 'orange': unknown material"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf(h + "50,0,0,1,0\n50,0,0,0.5,0.4\n").find("row 2 (line 3): the fractions sum to 0.9"),
      std::string::npos);
  EXPECT_NE(ErrorOf(h + "50,0,nan,1,0\n").find("row 1 (line 2), column 'b': 'nan' is not finite"),
            std::string::npos);
  EXPECT_NE(ErrorOf(h + "50,0,0,inf,0\n").find("column 'cyan': 'inf' is not finite"),
            std::string::npos);
  EXPECT_NE(ErrorOf(h + "50,0,0,1\n")
                .find("row 1 (line 2): has 4 fields, the header 5 (column "
                      "'magenta' onwards missing)"),
            std::string::npos);
  EXPECT_NE(ErrorOf(h + ",,,1,0\n").find("column 'L': empty (measure the swatch"),
            std::string::npos);
  EXPECT_NE(ErrorOf(h + "50,0,0,x,0\n").find("'x' is not a number"), std::string::npos);
  EXPECT_NE(ErrorOf(h + "50,0,0,1.5,-0.5\n").find("column 'magenta': fraction -0.5 is negative"),
            std::string::npos);
  EXPECT_NE(ErrorOf(h + "150,0,0,1,0\n").find("L* = 150 is outside [0, 100]"), std::string::npos);
  EXPECT_NE(ErrorOf("L,b,a,cyan\n").find("the header must be L,a,b"), std::string::npos);
  EXPECT_NE(ErrorOf("L,a,b,cyan,cyan\n").find("material 'cyan' named twice"), std::string::npos);
  EXPECT_NE(ErrorOf(h).find("no swatches"), std::string::npos);
  EXPECT_NE(ErrorOf("").find("empty"), std::string::npos);
  // Within the tolerance the fractions are accepted and normalised.
  const SwatchSet ok = ParseSwatchCsv(h + "50,0,0,0.3333,0.6665\n", "S.csv", Cmy());
  EXPECT_NEAR(ok.swatches[0].fractions[0] + ok.swatches[0].fractions[1], 1.0, 1e-15);
}

// Messages quoted the file's bytes as they were: a quoted line break split the message in two, a
// NUL cut it short, a CR-only or binary file put raw control bytes on the terminal.
TEST(SwatchCsv, MessagesAreOneLineWhateverTheBytes) {
  const std::string h = "L,a,b,cyan,magenta\n";
  const std::string newline = ErrorOf(h + "\"5\n0\",0,0,1,0\n");
  EXPECT_NE(newline.find("column 'L': '5\\n0' is not a number"), std::string::npos) << newline;
  const std::string nul = ErrorOf(h + std::string("50\0,0,0,1,0\n", 12));
  EXPECT_NE(nul.find("'50\\0' is not a number"), std::string::npos) << nul;
  const std::string cr = ErrorOf("L,a,b,cyan,magenta\r50,0,0,1,0\r");
  EXPECT_NE(cr.find("line 1: a carriage return without a line feed"), std::string::npos) << cr;
  const std::string binary = ErrorOf(std::string("\x89PNG\x1a\n\x1b[31m\xff\xfe", 13));
  EXPECT_NE(binary.find("\\x89PNG\\x1a"), std::string::npos) << binary;
  EXPECT_NE(ErrorOf("L,a,b,cy\x1b[2Jan\n").find("'cy\\x1b[2Jan': unknown material"),
            std::string::npos);
  for (const std::string& e : {newline, nul, cr, binary})
    for (const char c : e) EXPECT_FALSE(static_cast<unsigned char>(c) < 0x20 || c == 0x7f) << e;
  // UTF-8 stays as it is.
  EXPECT_NE(ErrorOf(h + "50,0,0,\xc2\xbd,0\n").find("'\xc2\xbd' is not a number"),
            std::string::npos);
}

TEST(SwatchCsv, TemplateReadsBackAsTheChartsMixtures) {
  const std::vector<std::vector<double>> mixtures = ChartMixtures(3, true);
  std::string csv = SwatchCsvTemplate({"cyan", "magenta", "yellow"}, mixtures);
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "L,a,b,cyan,magenta,yellow");
  // Fill in L,a,b: every line's first two commas follow an empty field.
  std::string filled;
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  filled = line + "\n";
  while (std::getline(in, line)) filled += "50,1,2" + line.substr(2) + "\n";
  const SwatchSet set = ParseSwatchCsv(filled, "S.csv", Cmy());
  ASSERT_EQ(set.swatches.size(), mixtures.size());
  for (std::size_t k = 0; k < mixtures.size(); ++k)
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(set.swatches[k].fractions[i], mixtures[k][i], 1e-6);
}

// ---- the swatch chart ----

TEST(SwatchChart, MixturesAreSinglesPairsAndTriples) {
  const auto m = ChartMixtures(5, true);
  EXPECT_EQ(m.size(), 5u + 10u * 3u + 10u);
  EXPECT_EQ(ChartMixtures(5, false).size(), 35u);
  EXPECT_EQ(ChartMixtures(8, true).size(), 8u + 28u * 3u + 56u);
  for (const auto& w : m) {
    double s = 0;
    for (double v : w) s += v;
    EXPECT_NEAR(s, 1.0, 1e-12);
  }
  EXPECT_THROW(ChartMixtures(9, true), Error);
}

// Finer levels: pairs at k/L, exact fractions, and the automatic levels determine the fit for
// every input count (each 5-fold training set holds at least 6 n - 3 swatches).
TEST(SwatchChart, LevelsPerPairAndAutomaticLevelsDetermineTheFit) {
  const auto eighths = ChartMixtures(2, true, 8);
  ASSERT_EQ(eighths.size(), 2u + 7u);
  for (int k = 1; k <= 7; ++k) {  // after the two pure ones: 7/8, 6/8, ... 1/8 of the first
    EXPECT_DOUBLE_EQ(eighths[1 + k][0], (8 - k) / 8.0);
    EXPECT_DOUBLE_EQ(eighths[1 + k][1], k / 8.0);
  }
  EXPECT_EQ(ChartMixtures(5, true), ChartMixtures(5, true, 4));  // quarters, as before
  EXPECT_THROW(ChartMixtures(3, true, 1), Error);
  // Hand-counted: n + C(n,2) (L - 1) + C(n,3); training set = count - ceil(count / 5).
  //   n 2: L 16, 2 + 15 = 17, 17 - 4 = 13 >= 9 (L 10: 11 - 3 = 8 < 9)
  //   n 3: L 8, 3 + 21 + 1 = 25, 20 >= 15 (L 5: 16 - 4 = 12 < 15)
  //   n 4: L 5, 4 + 24 + 4 = 32, 25 >= 21 (L 4: 26 - 6 = 20 < 21)
  //   n 5: L 4, 5 + 30 + 10 = 45, 36 >= 27
  const int want_levels[] = {16, 8, 5, 4, 4, 4, 4}, want_count[] = {17, 25, 32, 45, 71, 105, 148};
  for (int n = 2; n <= 8; ++n) {
    SCOPED_TRACE(n);
    const int levels = AutoLevels(n, true);
    EXPECT_EQ(levels, want_levels[n - 2]);
    const int count = ChartSwatchCount(n, true, levels);
    EXPECT_EQ(count, want_count[n - 2]);
    EXPECT_EQ(static_cast<int>(ChartMixtures(n, true, levels).size()), count);
    EXPECT_TRUE(ChartDetermined(count, n, kDefaultColorFolds));
    EXPECT_GE(count, ColorFitParameters(n));
  }
  EXPECT_FALSE(ChartDetermined(ChartSwatchCount(2, true, 4), 2, 5));  // 5 swatches, 9 parameters
  EXPECT_FALSE(ChartDetermined(ChartSwatchCount(4, true, 4), 4, 5));
  // The chart lays out the automatic levels.
  const Materials cmy = Cmy();
  const SwatchChart chart =
      LayOutSwatchChart(cmy, LoadPrinter(DataFile("printers/mixing-5.json")), {});
  EXPECT_EQ(chart.levels, 8);
  EXPECT_EQ(chart.swatches.size(), 25u);
}

// The two-input hotend's chart: at quarters (5 swatches for 9 parameters) the cross-validated fit
// is worse than the unfitted start; the automatic sixteenths are determined and beat it, on
// synthetic swatches of a known two-constant model (sigma 0.3).
TEST(ColorFit, TwoInputChartIsDeterminedAndCrossValidatesBetterThanItsStart) {
  const Materials def = LoadMaterials(DefaultMaterialsPath());
  const std::vector<color::Vec3<double>> base{def.items[0].reflectance, def.items[1].reflectance};
  for (std::uint64_t seed : {1u, 3u}) {
    SCOPED_TRACE(seed);
    const testing::SyntheticTruth t = testing::MakeSyntheticTruth({"cyan", "magenta"}, base, seed);
    const int levels = AutoLevels(2, true);
    const auto mixtures = ChartMixtures(2, true, levels);
    ASSERT_TRUE(ChartDetermined(static_cast<int>(mixtures.size()), 2, 5));
    const CrossValidation cv =
        CrossValidate(t.start, MeasureSwatches(t.truth, mixtures, 0.3, seed + 100), 5, 1, {});
    EXPECT_LT(cv.fitted.mean, cv.start.mean);
    EXPECT_LT(cv.fitted.median, 0.2 * cv.start.median);
    EXPECT_LT(cv.fitted.median, 1.0);
    // Measured at quarters: mean 13.67 against 4.55 (seed 1), 5.24 against 3.22 (seed 3).
    const CrossValidation quarters = CrossValidate(
        t.start, MeasureSwatches(t.truth, ChartMixtures(2, true, 4), 0.3, seed + 100), 5, 1, {});
    EXPECT_GT(quarters.fitted.mean, quarters.start.mean);
  }
}

// Reads the chart's G-code back as firmware runs it, in every flavour: each extruding move lies
// inside exactly one square of the layout, carries that swatch's mix, and every square's layers
// are filled edge to edge at their heights.
TEST(SwatchChart, GcodeParsesBackToTheLayout) {
  const Materials materials = LoadMaterials(DefaultMaterialsPath());
  PrinterDescription printer = LoadPrinter(DataFile("printers/mixing-5.json"));
  SwatchChartOptions options;
  options.size = 6;
  options.layers = 3;
  options.gap = 2;
  options.triples = false;
  for (const auto& [flavor, mixing] : {std::pair{GcodeFlavor::kMarlin, MarlinMixing::kM165},
                                       {GcodeFlavor::kMarlin, MarlinMixing::kG1},
                                       {GcodeFlavor::kMarlin, MarlinMixing::kM163},
                                       {GcodeFlavor::kRrf, MarlinMixing::kM165}}) {
    printer.marlin_mixing = mixing;
    const SwatchChart chart = LayOutSwatchChart(materials, printer, options);
    const nlohmann::json layout = SwatchLayoutJson(chart);
    const testing::ParsedProgram prog =
        testing::InterpretGcode(SwatchChartGcode(chart, printer, flavor), materials.size());
    ASSERT_EQ(layout["swatches"].size(), 35u);
    std::vector<int> moves(35, 0);
    std::vector<std::array<double, 4>> box(35, {1e9, -1e9, 1e9, -1e9});
    std::vector<std::set<double>> heights(35);
    const double w = printer.line_width;
    for (const testing::ParsedMove& m : prog.moves) {
      int found = -1;
      for (int k = 0; k < 35; ++k) {
        const auto& s = layout["swatches"][k];
        const double x = s["x"], y = s["y"], size = s["size"];
        auto inside = [&](double px, double py) {
          return px >= x + w / 2 - 1e-6 && px <= x + size - w / 2 + 1e-6 &&
                 py >= y + w / 2 - 1e-6 && py <= y + size - w / 2 + 1e-6;
        };
        if (inside(m.x0, m.y0) && inside(m.x1, m.y1)) found = k;
      }
      ASSERT_GE(found, 0) << "a bead outside every square, at " << m.x1 << " " << m.y1;
      ++moves[found];
      const auto& s = layout["swatches"][found];
      for (int i = 0; i < materials.size(); ++i)
        EXPECT_NEAR(m.mix[i], s["fractions"][materials.items[i].name].get<double>(), 1e-9)
            << "swatch " << s["number"];
      box[found] = {std::min({box[found][0], m.x0, m.x1}), std::max({box[found][1], m.x0, m.x1}),
                    std::min({box[found][2], m.y0, m.y1}), std::max({box[found][3], m.y0, m.y1})};
      heights[found].insert(std::round(m.z1 * 1000) / 1000);
      EXPECT_NEAR(
          m.e,
          std::hypot(m.x1 - m.x0, m.y1 - m.y0) * w * printer.layer_height / printer.FilamentArea(),
          1e-6);
    }
    for (int k = 0; k < 35; ++k) {
      const auto& s = layout["swatches"][k];
      const double x = s["x"], y = s["y"], size = s["size"];
      EXPECT_GT(moves[k], 0);
      EXPECT_NEAR(box[k][0], x + w / 2, 1e-3);
      EXPECT_NEAR(box[k][1], x + size - w / 2, 1e-3);
      EXPECT_NEAR(box[k][2], y + w / 2, 1e-3);
      EXPECT_NEAR(box[k][3], y + size - w / 2, 1e-3);
      EXPECT_EQ(heights[k], (std::set<double>{0.2, 0.4, 0.6}));
    }
    // Numbering: 1 at the back left, then left to right.
    EXPECT_EQ(layout["swatches"][0]["x"].get<double>(), printer.origin[0]);
    EXPECT_GT(layout["swatches"][0]["y"].get<double>(), layout["swatches"][34]["y"].get<double>());
    EXPECT_GT(layout["swatches"][1]["x"].get<double>(), layout["swatches"][0]["x"].get<double>());
    EXPECT_LE(prog.mix_sum_error, 1e-9);
  }
}

TEST(SwatchChart, RefusesWhatDoesNotFitOrFlush) {
  const Materials materials = LoadMaterials(DefaultMaterialsPath());
  const PrinterDescription printer = LoadPrinter(DataFile("printers/mixing-5.json"));
  SwatchChartOptions big;
  big.size = 60;
  EXPECT_THROW(LayOutSwatchChart(materials, printer, big), Error);
  SwatchChartOptions thin;
  thin.size = 4;
  thin.layers = 3;
  thin.mixing_volume = 5;
  thin.dead_volume = 8;
  try {
    LayOutSwatchChart(materials, printer, thin);
    ADD_FAILURE() << "a chart that does not flush the nozzle was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("do not flush the nozzle"), std::string::npos);
  }
}

}  // namespace
}  // namespace fusedep
