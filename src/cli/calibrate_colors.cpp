// `fusedep calibrate swatches` (the swatch chart to print) and `fusedep calibrate colors` (the
// materials fitted to the measured chart): docs/calibrate-colors.md.
#include <fmt/format.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "calib/color_fit.h"
#include "calib/color_report.h"
#include "calib/swatch_chart.h"
#include "calib/swatches_csv.h"
#include "cli/common.h"
#include "cli/printers.h"
#include "paint/nozzle_units.h"
#include "print/printer.h"
#include "util/error.h"
#include "util/files.h"
#include "util/json.h"

namespace fusedep::cli {

namespace {

namespace fs = std::filesystem;

struct SwatchesArgs {
  std::string printer, materials, nozzle, output, gcode_flavor, marlin_mixing;
  SwatchChartOptions chart;
  bool no_triples = false, unchecked = false;
  int preview_scale = 4;
};

void RunSwatches(const SwatchesArgs& a) {
  PrinterDescription printer = run::LoadPrinterOption(a.printer);
  run::ApplyMarlinMixing(printer, a.marlin_mixing);
  const Materials materials = run::LoadMaterialsFor(a.materials, printer);
  const GcodeFlavor flavor =
      a.gcode_flavor.empty() ? printer.flavor : ParseGcodeFlavor(a.gcode_flavor);
  SwatchChartOptions options = a.chart;
  options.triples = !a.no_triples;
  if (!a.unchecked) {
    const VolumeNozzle nozzle = LoadVolumeNozzle(NozzlePathFor(a.nozzle, printer));
    options.mixing_volume = nozzle.mixing_volume;
    options.dead_volume = nozzle.dead_volume;
  }
  const SwatchChart chart = LayOutSwatchChart(materials, printer, options);
  const std::string gcode = SwatchChartGcode(chart, printer, flavor);
  std::vector<std::vector<double>> mixtures;
  for (const ChartSwatch& s : chart.swatches) mixtures.push_back(s.fractions);
  const fs::path dir(a.output);
  CreateOutputFolder(dir);
  WriteFileAtomically(dir / "swatches.gcode", gcode);
  WriteFileAtomically(dir / "layout.json", DumpJson(SwatchLayoutJson(chart), 2) + "\n");
  WriteFileAtomically(dir / "SWATCHES.csv", SwatchCsvTemplate(chart.materials, mixtures));
  SavePng(dir / "preview.png", SwatchChartPreview(chart, materials, a.preview_scale));
  fmt::print(
      "{}: {} swatches of {:.1f} mm ({} x {} grid, {:.0f} x {:.0f} mm), {} layers; "
      "swatches.gcode ({}), layout.json, SWATCHES.csv, preview.png\n",
      a.output, chart.swatches.size(), chart.size, chart.columns, chart.rows, chart.width,
      chart.depth, chart.layers, GcodeFlavorName(flavor));
  const int n = materials.size(), count = static_cast<int>(chart.swatches.size());
  fmt::print(
      "  pairs in {} levels (1/{} steps); {} swatches for the fit's {} parameters ({} "
      "materials)\n",
      chart.levels, chart.levels, count, ColorFitParameters(n), n);
  if (!ChartDetermined(count, n, kDefaultColorFolds))
    fmt::print(stderr,
               "warning: {} swatches leave a {}-fold cross-validation's training sets short of "
               "the {} parameters: the fit is underdetermined; use more --levels (automatic: "
               "{})\n",
               count, kDefaultColorFolds, ColorFitParameters(n), AutoLevels(n, options.triples));
  if (chart.flush_volume > 0)
    fmt::print(
        "  each swatch's lower layers extrude {:.0f} mm^3; the nozzle needs {:.0f} mm^3 "
        "to reach 99.9 % of a new mix\n",
        chart.below_top_volume, chart.flush_volume);
}

struct ColorsArgs {
  std::string swatches, materials, output, test, report;
  int folds = kDefaultColorFolds;
  bool accept_worse = false;
  std::uint64_t seed = 1;
  ColorFitOptions fit;
};

void PrintTable(const CrossValidation& cv, const ErrorSummary& in_sample) {
  fmt::print("\nCIEDE2000 of the predicted swatch colours ({} swatches)\n", cv.fitted_de.size());
  fmt::print("  {:<34} {:>7} {:>7} {:>7} {:>7}\n", "model", "median", "mean", "p95", "max");
  auto row = [](const std::string& name, const ErrorSummary& s) {
    fmt::print("  {:<34} {:>7.2f} {:>7.2f} {:>7.2f} {:>7.2f}\n", name, s.median, s.mean, s.p95,
               s.max);
  };
  row("start (unfitted)", cv.start);
  row(fmt::format("fitted, {}-fold cross-validated", cv.folds), cv.fitted);
  row("fitted on all swatches (in-sample)", in_sample);
}

nlohmann::json Figures(const ColorsArgs& a, const SwatchSet& set, const Materials& start,
                       const ColorFit& fit, const CrossValidation& cv,
                       const ErrorSummary& in_sample) {
  return {{"swatches", set.source},
          {"swatches_hash", fmt::format("{:016x}", set.hash)},
          {"swatch_count", set.swatches.size()},
          {"start", start.source},
          {"start_hash", fmt::format("{:016x}", start.hash)},
          {"model", "two-constant Kubelka-Munk per linear-sRGB channel"},
          {"loss", a.fit.loss},
          {"loss_scale_de2000", a.fit.loss_scale},
          {"scale_reference",
           fit.reference >= 0 ? start.items[fit.reference].name : std::string("none")},
          {"iterations", fit.iterations},
          {"converged", fit.converged},
          {"cross_validation",
           {{"folds", cv.folds},
            {"seed", cv.seed},
            {"fitted", SummaryJson(cv.fitted)},
            {"start", SummaryJson(cv.start)}}},
          {"in_sample", SummaryJson(in_sample)}};
}

// predictions.csv: each test row as read, then the fitted model's colour and its DeltaE2000.
std::string Predictions(const SwatchSet& test, const Materials& fitted) {
  std::string out;
  for (std::size_t c = 0; c < test.header.size(); ++c)
    out += (c ? "," : "") + CsvField(test.header[c]);
  out += ",predicted_L,predicted_a,predicted_b,de2000\n";
  const std::vector<double> de = SwatchErrors(fitted, test.swatches);
  for (std::size_t r = 0; r < test.swatches.size(); ++r) {
    const CsvRecord& rec = test.records[r];
    for (std::size_t c = 0; c < rec.fields.size(); ++c)
      out += (c ? "," : "") + CsvField(rec.fields[c]);
    const color::Vec3<double> lab = PredictLab(fitted, test.swatches[r].fractions);
    out += fmt::format(",{:.4f},{:.4f},{:.4f},{:.4f}\n", lab[0], lab[1], lab[2], de[r]);
  }
  return out;
}

void WriteReport(const fs::path& dir, const nlohmann::json& figures, const SwatchSet& set,
                 const CrossValidation& cv, const Materials& start, const Materials& fitted) {
  CreateOutputFolder(dir);
  nlohmann::json report = figures;
  nlohmann::json per = nlohmann::json::array();
  const std::vector<double> in_sample = SwatchErrors(fitted, set.swatches);
  for (std::size_t j = 0; j < set.swatches.size(); ++j)
    per.push_back({{"row", set.swatches[j].row},
                   {"fold", cv.fold[j]},
                   {"start_de2000", cv.start_de[j]},
                   {"cross_validated_de2000", cv.fitted_de[j]},
                   {"in_sample_de2000", in_sample[j]}});
  report["per_swatch"] = std::move(per);
  WriteFileAtomically(dir / "report.json", DumpJson(report, 2) + "\n");
  WriteFileAtomically(dir / "cross-validation.svg", CrossValidationSvg(cv));
  SavePng(dir / "swatches.png", SwatchComparisonImage(set.swatches, start, fitted));
}

void RunColors(const ColorsArgs& a) {
  CheckColorFitOptions(a.fit);
  const fs::path start_path = a.materials.empty() ? DefaultMaterialsPath() : fs::path(a.materials);
  const std::string start_text = ReadFile(start_path, kMaxJsonFileBytes);
  const Materials start = ParseMaterials(start_text, start_path.string());
  const nlohmann::json start_doc = ParseJson(start_text, start_path.string());
  const SwatchSet set = LoadSwatchCsv(a.swatches, start);
  std::optional<SwatchSet> test;
  if (!a.test.empty()) test = LoadSwatchCsv(a.test, start);
  if (set.swatches.size() < 2)
    throw Error(
        fmt::format("{}: {} swatch; the cross-validation needs at least 2 (measure the "
                    "whole chart: fusedep calibrate swatches)",
                    set.source, set.swatches.size()));
  if (a.folds > static_cast<int>(set.swatches.size()))
    throw Error(
        fmt::format("--folds {} is more than the {} swatches of {} (each fold holds out "
                    "at least one); use --folds {} or fewer",
                    a.folds, set.swatches.size(), set.source, set.swatches.size()));
  std::set<int> used;
  for (const Swatch& sw : set.swatches)
    for (int i = 0; i < start.size(); ++i)
      if (sw.fractions[i] > 0) used.insert(i);
  const int used_count = static_cast<int>(used.size());
  const int parameters = ColorFitParameters(used_count);
  const bool determined =
      ChartDetermined(static_cast<int>(set.swatches.size()), used_count, a.folds);
  if (!determined)
    fmt::print(stderr,
               "warning: {} swatches for {} parameters ({} materials): the {}-fold "
               "cross-validation's training sets are underdetermined; print and measure a chart "
               "with more levels (fusedep calibrate swatches --levels; its default is determined)"
               "\n",
               set.swatches.size(), parameters, used_count, a.folds);
  // Where the outputs go is checked before the work, not after the fits.
  CheckOutputFolder(fs::path(a.output).parent_path());
  CheckOutputFolder(a.report);
  CrossValidation cv;
  {
    ProgressBar bar("cross-validation", a.folds, "fits");
    cv = CrossValidate(start, set.swatches, a.folds, a.seed, a.fit,
                       [&bar, &a](double f) { bar.Update(f * a.folds); });
  }
  if (cv.fitted.mean > cv.start.mean && !a.accept_worse)
    throw Error(fmt::format(
        "the fit cross-validates worse than its start (held-out mean CIEDE2000 {:.2f} against "
        "{:.2f} for the unfitted materials; median {:.2f} against {:.2f}), so {} was not "
        "written: {}; pass --accept-worse to write it anyway",
        cv.fitted.mean, cv.start.mean, cv.fitted.median, cv.start.median, a.output,
        determined ? fmt::format("the model does not fit these {} readings better than the start "
                                 "(a mismeasured swatch? check the report of --accept-worse)",
                                 set.swatches.size())
                   : fmt::format("{} swatches are too few for {} parameters (print and measure "
                                 "a chart with more levels: fusedep calibrate swatches --levels)",
                                 set.swatches.size(), parameters)));
  const ColorFit fit = FitMaterials(start, set.swatches, a.fit);
  const ErrorSummary in_sample = Summarize(SwatchErrors(fit.fitted, set.swatches));
  const nlohmann::json figures = Figures(a, set, start, fit, cv, in_sample);
  const std::string fitted_text = FittedMaterialsJson(
      fit, start, set, figures, start_doc.contains("optics") ? start_doc["optics"] : nullptr);
  ParseMaterials(fitted_text, a.output);  // what is written must load back
  const fs::path out(a.output);
  if (out.has_parent_path()) CreateOutputFolder(out.parent_path());
  WriteFileAtomically(out, fitted_text);
  if (test)
    WriteFileAtomically(out.parent_path() / "predictions.csv", Predictions(*test, fit.fitted));
  if (!a.report.empty()) WriteReport(a.report, figures, set, cv, start, fit.fitted);
  PrintTable(cv, in_sample);
  if (cv.fitted.mean > cv.start.mean)
    fmt::print(stderr,
               "warning: written as asked (--accept-worse), although it cross-validates worse "
               "than its start (held-out mean CIEDE2000 {:.2f} against {:.2f})\n",
               cv.fitted.mean, cv.start.mean);
  fmt::print("\n{}: {} materials fitted ({} fixed by {}'s scattering), {} iterations{}\n", a.output,
             std::count(fit.was_fitted.begin(), fit.was_fitted.end(), true), "scale",
             fit.reference >= 0 ? start.items[fit.reference].name : "none", fit.iterations,
             fit.converged ? "" : " (stopped before converging)");
  if (test) {
    const ErrorSummary t = Summarize(SwatchErrors(fit.fitted, test->swatches));
    fmt::print("test set {}: {} swatches, CIEDE2000 median {:.2f}, mean {:.2f}, p95 {:.2f}; {}\n",
               a.test, t.count, t.median, t.mean, t.p95,
               (out.parent_path() / "predictions.csv").string());
  }
}

void RegisterSwatches(CLI::App& calibrate) {
  auto a = std::make_shared<SwatchesArgs>();
  CLI::App* cmd = calibrate.add_subcommand(
      "swatches",
      "Write the G-code of a swatch chart for the materials, its layout and a "
      "SWATCHES.csv template to fill in with measured colours");
  cmd->add_option("--printer", a->printer, PrinterOptionHelp("bed, bead, start and end code"));
  cmd->add_option(
      "--materials", a->materials,
      "Materials file; default: the printer's, else " + DefaultMaterialsPath().string());
  cmd->add_option("-o,--output", a->output, "Output folder")->required()->check(NonEmptyPath());
  cmd->add_option("--size", a->chart.size, "Side of each square (mm)")
      ->capture_default_str()
      ->check(NumberIn(kMinSwatchSize, kMaxSwatchSize, "mm"));
  cmd->add_option("--gap", a->chart.gap, "Gap between squares (mm)")
      ->capture_default_str()
      ->check(NumberIn(0, kMaxSwatchGap, "mm"));
  cmd->add_option("--layers", a->chart.layers, "Layers per swatch")
      ->capture_default_str()
      ->check(IntegerIn(kSwatchTopLayers + 1, kMaxSwatchLayers));
  cmd->add_option("--columns", a->chart.columns, "Squares per row (0: automatic)")
      ->capture_default_str()
      ->check(IntegerIn(0, kMaxSwatchColumns));
  cmd->add_flag("--no-triples", a->no_triples, "Leave out the equal-thirds triples");
  cmd->add_option("--levels", a->chart.levels,
                  "Mixing levels per pair: pairs at k/levels (0: automatic, the coarsest that "
                  "determines the fit: 16 for 2 materials, 8 for 3, 5 for 4, 4 for 5 to 8)")
      ->capture_default_str()
      ->check(CLI::Range(0, kMaxChartLevels));
  cmd->add_option(
      "--nozzle", a->nozzle,
      "Nozzle file whose volumes the lower layers must flush; default: " + DefaultNozzlePath());
  cmd->add_flag("--no-flush-check", a->unchecked, "Do not check the flush against a nozzle");
  cmd->add_option("--gcode-flavor", a->gcode_flavor, "marlin or rrf: overrides the printer's");
  AddMarlinMixingOption(cmd, a->marlin_mixing);
  cmd->add_option("--preview-scale", a->preview_scale, "Preview pixels per mm")
      ->capture_default_str()
      ->check(IntegerIn(1, 20));
  cmd->callback([a] {
    OutputTransaction outputs;
    RunSwatches(*a);
    outputs.Commit();
  });
}

void RegisterColors(CLI::App& calibrate) {
  auto a = std::make_shared<ColorsArgs>();
  CLI::App* cmd = calibrate.add_subcommand(
      "colors",
      "Fit the materials' absorption and scattering (two-constant Kubelka-Munk) to "
      "measured swatches, cross-validated");
  cmd->add_option("SWATCHES", a->swatches, "Measured swatches: L,a,b,<material>,...")->required();
  cmd->add_option("--materials", a->materials,
                  "Starting materials file (its names are the CSV's columns); default: " +
                      DefaultMaterialsPath().string());
  cmd->add_option("-o,--output", a->output, "Fitted materials file (JSON)")
      ->required()
      ->check(NonEmptyPath());
  cmd->add_option("--folds", a->folds, "Folds of the cross-validation")
      ->capture_default_str()
      ->check(IntegerIn(2, static_cast<std::int64_t>(kMaxSwatches)));
  cmd->add_option("--seed", a->seed, "Seed of the folds' shuffle")
      ->capture_default_str()
      ->check(IntegerIn(0, std::numeric_limits<std::int64_t>::max()));
  cmd->add_option("--test", a->test,
                  "Held-out swatches (same format): writes predictions.csv "
                  "beside the fitted file");
  cmd->add_option("--report", a->report, "Folder for report.json and the fit's figures");
  cmd->add_flag("--accept-worse", a->accept_worse,
                "Write the fitted file even when it cross-validates worse (higher held-out mean "
                "CIEDE2000) than the unfitted start");
  cmd->add_option("--loss", a->fit.loss, "soft_l1, huber, cauchy or none")->capture_default_str();
  cmd->add_option("--loss-scale", a->fit.loss_scale, "DeltaE2000 where the robust loss bends")
      ->capture_default_str()
      ->check(PositiveNumber(kMaxLossScale, "DeltaE2000"));
  cmd->add_option("--iterations", a->fit.max_iterations, "Most solver iterations per fit")
      ->capture_default_str()
      ->check(IntegerIn(1, kMaxFitIterations));
  cmd->add_option("--threads", a->fit.threads, "Solver threads")
      ->capture_default_str()
      ->check(IntegerIn(1, kMaxFitThreads));
  cmd->callback([a] {
    OutputTransaction outputs;
    RunColors(*a);
    outputs.Commit();
  });
}

}  // namespace

void RegisterCalibrateColors(CLI::App& calibrate) {
  RegisterSwatches(calibrate);
  RegisterColors(calibrate);
}

}  // namespace fusedep::cli
