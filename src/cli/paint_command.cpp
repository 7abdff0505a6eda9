// `fusedep paint`: options, loading the inputs, progress and the outputs; the work is src/paint/.
#include <fmt/format.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <memory>

#include "cli/common.h"
#include "cli/paint_config.h"
#include "cli/printers.h"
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

// Refuses a file fusedep has painted already (a second paint would plan over mix commands).
void RefusePainted(const Toolpath& toolpath, const std::string& name) {
  const std::string_view head = std::string_view(toolpath.text).substr(0, 1 << 16);
  if (head.find("\n; painted by fusedep ") != std::string_view::npos ||
      head.rfind("; painted by fusedep ", 0) == 0)
    throw Error(fmt::format(
        "{}: already painted by fusedep (paint the slicer's own G-code; a post-processing script "
        "must run once)",
        name));
}

// The outputs: the painted G-code in place (with its backup) or into the folder, and the
// preview, plot and metrics into the folder when there is one.
void WriteOutputs(const PaintArgs& a, const Toolpath& toolpath, const PaintResult& r) {
  if (a.in_place) {
    if (a.backup) WriteFileAtomically(a.gcode + ".bak", toolpath.text);
    WriteFileAtomically(a.gcode, r.gcode);
  }
  if (a.output.empty()) return;
  const fs::path dir = a.output;
  MakeFolder(dir);
  if (!a.in_place) WriteFileAtomically(dir / "painted.gcode", r.gcode);
  SavePng(dir / "preview.png", r.preview);
  WriteFileAtomically(dir / "layers.svg", r.plot_svg);
  WriteFileAtomically(dir / "metrics.json", DumpJson(r.metrics, 2) + "\n");
}

// The one line a post-processing run prints: what was painted, how well, and how much changed.
void PrintInPlaceSummary(const PaintArgs& a, const nlohmann::json& m) {
  const char* final_name = std::getenv("SLIC3R_PP_OUTPUT_NAME");  // PrusaSlicer, OrcaSlicer
  std::printf(
      "fusedep paint: %s painted in place%s%s (%s): visible DeltaE76 mean %.2f, %lld mix "
      "changes, %lld moves added, %lld tool changes removed\n",
      a.gcode.c_str(), final_name ? " for " : "", final_name ? final_name : "", a.planner.c_str(),
      m.value("de76_mean", 0.0), static_cast<long long>(m.value("mix_changes", 0)),
      static_cast<long long>(m.value("moves_added", 0)),
      static_cast<long long>(m["tools"].value("tool_changes_removed", 0)));
}

void RunPaint(const PaintArgs& a) {
  StageBars bars(!a.in_place);
  const Toolpath toolpath = LoadToolpath(a.gcode, [&](double f) { bars("read", f); });
  bars.Finish();
  RefusePainted(toolpath, a.gcode);
  std::vector<std::string> color = a.color;
  if (color.empty()) {
    if (!UsesSeveralTools(toolpath))
      throw Error(fmt::format(
          "{}: --color is required (the G-code prints with one tool; without --color fusedep "
          "paints a multi-material slice by tool)",
          a.gcode));
    color.push_back("tool");  // a multi-material slice: each tool its slicer colour
  }
  const PaintColors colors = MakePaintColors(toolpath, color);
  PrinterDescription printer = run::LoadPrinterOption(a.printer);
  run::ApplyMarlinMixing(printer, a.marlin_mixing);
  const Materials materials = run::LoadMaterialsFor(a.common.materials, printer);
  const VolumeNozzle nozzle = LoadVolumeNozzle(NozzlePathFor(a.nozzle, printer));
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
  s.start_purge.enabled = !a.no_start_purge;
  s.start_purge.line_width = printer.line_width;
  s.start_purge.layer_height = printer.layer_height;
  s.start_purge.travel_feed = printer.travel_speed * 60.0;
  s.start_purge.lift = printer.travel_lift;
  s.start_purge.bed_size = printer.bed_size;
  for (const std::string& p : [&] {
         auto all = s.baselines;
         all.push_back(s.planner);
         return all;
       }())
    MakeController(p, s.controller);  // an unknown planner fails before the work
  const GamutMap gamut = LoadGamut(materials, a.common);

  const PaintResult r = Paint(toolpath, colors, gamut, materials.Names(), nozzle, s,
                              [&](const std::string& stage, double f) { bars(stage, f); });
  bars.Finish();
  for (const std::string& w : r.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());

  WriteOutputs(a, toolpath, r);
  if (a.in_place) {
    PrintInPlaceSummary(a, r.metrics);
    return;
  }
  const fs::path dir = a.output;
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
  // The plan's figures above; what the written file deposits (merged, rounded mixes) can differ.
  const auto& written = r.metrics.at("written");
  std::printf("  as written (mixes merged and rounded): visible DeltaE76 mean %.2f (p95 %.2f)\n",
              number(written, "de76_mean"), number(written, "de76_p95"));
  const auto& purge = r.metrics.at("start_purge");
  if (purge.value("added_volume_mm3", 0.0) > 0)
    std::printf("  start purge: %.1f mm^3 added (the hidden lead-in held %.1f of %.1f mm^3)\n",
                purge.value("added_volume_mm3", 0.0), purge.value("hidden_volume_mm3", 0.0),
                purge.value("needed_volume_mm3", 0.0));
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
  cmd->add_option("--color", args->color,
                  "Colour source: gradient:z:C1,C2[,..], gradient:DX,DY,DZ:C1,C2[,..], "
                  "image:FILE[:-y|+y|-x|+x|+z|-z|cylinder], mesh:FILE.obj[:DX,DY,DZ] or "
                  "tool[:C0,C1,..]; NAME=SOURCE for one object of a plate (repeatable; "
                  "docs/paint.md). Default for a multi-material slice: tool (the slicer's "
                  "colours)");
  cmd->add_option("-o,--output", args->output,
                  "Output folder (painted.gcode, preview.png, layers.svg, metrics.json; with "
                  "--in-place all but painted.gcode)")
      ->check(NonEmptyPath());
  cmd->add_flag("--in-place", args->in_place,
                "Replace MODEL with the painted G-code (as a slicer's post-processing script: "
                "the G-code path last); prints one line");
  cmd->add_flag("--backup", args->backup, "With --in-place: keep the slicer's file as MODEL.bak");
  cmd->add_option("--config", args->config,
                  std::string("Options file (JSON; docs/paint.md); default: $") + kPaintConfigEnv);
  cmd->add_option("--planner", args->planner, "optimal, delay, naive or learned")
      ->capture_default_str();
  cmd->add_option("--compare", args->compare,
                  "Planners scored besides it, comma-separated (e.g. naive,delay)");
  cmd->add_option("--nozzle", args->nozzle,
                  "Nozzle file (mixing and dead volume, mm^3); default: the printer's, else " +
                      DefaultNozzlePath());
  cmd->add_option("--printer", args->printer,
                  PrinterOptionHelp("flavour, mixing mode, filament, merge tolerance, bed, "
                                    "materials and nozzle files"));
  cmd->add_option("--flavor", args->flavor, "marlin or rrf: overrides the printer file's");
  AddMarlinMixingOption(cmd, args->marlin_mixing);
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
  cmd->add_flag("--no-start-purge", args->no_start_purge,
                "Add no purge line when the hidden lead-in (skirt, brim, purge lines, inner walls "
                "before the first visible wall) is shorter than the nozzle's lag (docs/paint.md)");
  AddControllerOptions(cmd, args->controller_options);
  AddCommonOptions(cmd, args->common);
  cmd->callback([args, cmd] {
    if (args->config.empty())
      if (const char* env = std::getenv(kPaintConfigEnv)) args->config = env;
    if (!args->config.empty())
      ApplyPaintConfig(
          args->config, [cmd](const std::string& o) { return cmd->count(o) > 0; }, *args);
    if (!args->in_place && args->output.empty())
      throw Error(
          "paint: -o DIR is required (or --in-place, to edit the G-code as a slicer's "
          "post-processing script does)");
    if (args->backup && !args->in_place) throw Error("paint: --backup needs --in-place");
    ApplyThreads(args->common.threads);
    OutputTransaction outputs;  // every file of the paint, or none
    RunPaint(*args);
    outputs.Commit();
  });
}

}  // namespace fusedep::cli
