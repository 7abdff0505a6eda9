// `fusedep paint`: options, loading the inputs, progress and the outputs; the work is src/paint/.
#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <memory>

#include "cli/common.h"
#include "cli/progress.h"
#include "paint/paint.h"
#include "paint/preview.h"
#include "print/printer.h"
#include "util/error.h"
#include "util/files.h"
#include "util/json.h"

namespace fusedep::cli {

namespace {

namespace fs = std::filesystem;

struct PaintArgs {
  std::string gcode;
  std::string color;
  std::string output;
  std::string planner = "delay";
  std::string compare;
  std::string nozzle;
  std::string printer;
  std::string flavor;
  std::vector<std::string> visibility;
  double step_volume = 0;
  double merge_tolerance = -1;
  int preview_px = 360;
  ControllerOptions controller_options;
  CommonOptions common;
};

std::vector<std::string> SplitList(const std::string& s) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= s.size() && !s.empty()) {
    auto p = s.find(',', start);
    if (p == std::string::npos) p = s.size();
    if (p > start) out.push_back(s.substr(start, p - start));
    start = p + 1;
  }
  return out;
}

void RunPaint(const PaintArgs& a) {
  StageBars bars;
  const Toolpath toolpath = LoadToolpath(a.gcode, [&](double f) { bars("read", f); });
  bars.Finish();
  const auto source = MakeColorSource(a.color, ObjectBox(toolpath));
  const Materials materials = LoadMaterialsOption(a.common);
  const VolumeNozzle nozzle = LoadVolumeNozzle(a.nozzle.empty() ? DefaultNozzlePath() : a.nozzle);
  const PrinterDescription printer = LoadPrinter(run::PrinterPath(a.printer));
  const GcodeFlavor flavor = a.flavor.empty() ? printer.flavor : ParseGcodeFlavor(a.flavor);
  PaintSettings s;
  s.planner = a.planner;
  s.baselines = SplitList(a.compare);
  s.controller = a.controller_options;
  s.visibility = ParseVisibility(a.visibility);
  s.step_volume = a.step_volume;
  s.merge_tolerance = a.merge_tolerance >= 0 ? a.merge_tolerance : printer.merge_tolerance;
  s.dialect = MixDialectOf(printer, flavor);
  s.filament_diameter = printer.filament_diameter;
  s.preview_px = a.preview_px;
  s.threads = a.common.threads;
  for (const std::string& p : [&] {
         auto all = s.baselines;
         all.push_back(s.planner);
         return all;
       }())
    MakeController(p, s.controller);  // an unknown planner fails before the work
  const GamutMap gamut = LoadGamut(materials, a.common);

  const PaintResult r = Paint(toolpath, *source, gamut, materials.Names(), nozzle, s,
                              [&](const std::string& stage, double f) { bars(stage, f); });
  bars.Finish();

  const fs::path dir = a.output;
  MakeFolder(dir);
  WriteFileAtomically(dir / "painted.gcode", r.gcode);
  SavePng(dir / "preview.png", r.preview);
  WriteFileAtomically(dir / "layers.svg", r.plot_svg);
  WriteFileAtomically(dir / "metrics.json", DumpJson(r.metrics, 2) + "\n");
  auto number = [](const nlohmann::json& j, const char* key) {
    const auto it = j.find(key);
    return it != j.end() && it->is_number() ? it->get<double>() : std::nan("");
  };
  std::printf(
      "%s: %s, visible DeltaE76 mean %.2f (p95 %.2f), DeltaE2000 mean %.2f; %lld steps, "
      "%lld moves added\n",
      (dir / "painted.gcode").string().c_str(), a.planner.c_str(), number(r.metrics, "de76_mean"),
      number(r.metrics, "de76_p95"), number(r.metrics, "de2000_mean"),
      static_cast<long long>(number(r.metrics, "steps")),
      static_cast<long long>(number(r.metrics, "moves_added")));
  for (const auto& b : r.metrics.at("baselines"))
    std::printf("  %s: visible DeltaE76 mean %.2f (p95 %.2f), DeltaE2000 mean %.2f\n",
                b.value("planner", "").c_str(), number(b, "de76_mean"), number(b, "de76_p95"),
                number(b, "de2000_mean"));
}

}  // namespace

void RegisterPaintCommand(CLI::App& app) {
  auto args = std::make_shared<PaintArgs>();
  CLI::App* cmd = app.add_subcommand(
      "paint", "Colour a sliced object: plan the mix along a slicer's G-code and write it back");
  cmd->add_option("MODEL", args->gcode, "G-code from PrusaSlicer, OrcaSlicer or Cura")->required();
  cmd->add_option(
         "--color", args->color,
         "Colour source: gradient:z:C1,C2[,..], gradient:DX,DY,DZ:C1,C2[,..] or "
         "image:FILE[:-y|+y|-x|+x|+z|-z|cylinder] or mesh:FILE.obj[:DX,DY,DZ] (docs/paint.md)")
      ->required();
  cmd->add_option("-o,--output", args->output, "Output folder")->required()->check(NonEmptyPath());
  cmd->add_option("--planner", args->planner, "optimal, delay, naive or learned")
      ->capture_default_str();
  cmd->add_option("--compare", args->compare,
                  "Planners scored besides it, comma-separated (e.g. naive,delay)");
  cmd->add_option("--nozzle", args->nozzle,
                  "Nozzle file (mixing and dead volume, mm^3); default: " + DefaultNozzlePath());
  cmd->add_option("--printer", args->printer,
                  "Printer description, a file or the name of one in data/printers (flavour, "
                  "mixing mode, filament, merge tolerance); default: " +
                      DefaultPrinterPath().string());
  cmd->add_option("--flavor", args->flavor, "marlin or rrf: overrides the printer file's");
  cmd->add_option("--visibility", args->visibility,
                  "feature=weight overrides of the visibility weights (repeatable; e.g. "
                  "infill=0.2)");
  cmd->add_option("--step-volume", args->step_volume,
                  "Planning step in mm^3 (default: mixing volume / 10, rounded so that the dead "
                  "volume is a whole number of steps)")
      ->check(PositiveNumber(kMaxNozzleVolume, "mm^3"));
  cmd->add_option("--merge-tolerance", args->merge_tolerance,
                  "Merge steps while every mix fraction spans at most this (default: the "
                  "printer's merge_tolerance)")
      ->check(NumberIn(0, 0.999, ""));
  cmd->add_option("--preview-size", args->preview_px, "Side of one preview panel, px")
      ->capture_default_str()
      ->check(IntegerIn(kMinPreviewPanel, kMaxPreviewPanel));
  AddControllerOptions(cmd, args->controller_options);
  AddCommonOptions(cmd, args->common);
  cmd->callback([args] {
    ApplyThreads(args->common.threads);
    OutputTransaction outputs;  // every file of the paint, or none
    RunPaint(*args);
    outputs.Commit();
  });
}

}  // namespace fusedep::cli
