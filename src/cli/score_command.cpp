// `fusedep score`: options, loading the inputs, progress and the outputs; the work is
// src/paint/score.cpp.
#include <fmt/format.h>

#include <filesystem>
#include <memory>
#include <optional>

#include "cli/common.h"
#include "cli/progress.h"
#include "paint/score.h"
#include "print/printer.h"
#include "util/error.h"
#include "util/files.h"
#include "util/json.h"

namespace fusedep::cli {

namespace {

namespace fs = std::filesystem;

struct ScoreArgs {
  std::string gcode;
  std::string color;
  std::string output;
  std::string nozzle;
  std::string printer;
  std::string flavor;
  std::vector<std::string> visibility;
  double step_volume = 0;
  int preview_px = 360;
  CommonOptions common;
};

void RunScore(const ScoreArgs& a) {
  StageBars bars;
  const Toolpath toolpath = LoadToolpath(a.gcode, [&](double f) { bars("read", f); });
  bars.Finish();
  const auto source = a.color.empty() ? nullptr : MakeColorSource(a.color, ObjectBox(toolpath));
  const Materials materials = LoadMaterialsOption(a.common);
  const VolumeNozzle nozzle = LoadVolumeNozzle(a.nozzle.empty() ? DefaultNozzlePath() : a.nozzle);
  const PrinterDescription printer = LoadPrinter(run::PrinterPath(a.printer));
  ScoreSettings s;
  s.visibility = ParseVisibility(a.visibility);
  s.step_volume = a.step_volume;
  if (!a.flavor.empty()) s.flavor = ParseGcodeFlavor(a.flavor);
  s.fallback_flavor = printer.flavor;
  s.rrf_tool = printer.rrf_tool;
  s.filament_diameter = printer.filament_diameter;
  s.preview_px = a.preview_px;
  s.threads = a.common.threads;
  const KubelkaMunk km(materials);
  std::optional<GamutMap> gamut;
  if (source) gamut.emplace(LoadGamut(materials, a.common));

  ScoreResult r = [&] {
    try {
      return ScoreGcode(toolpath, source.get(), gamut ? &*gamut : nullptr, km, materials.Names(),
                        nozzle, s, [&](const std::string& stage, double f) { bars(stage, f); });
    } catch (const Error& e) {  // the file's errors name its lines; say which file
      const std::string what = e.what();
      throw Error(what.starts_with("G-code") ? fmt::format("{}: {}", a.gcode, what) : what);
    }
  }();
  bars.Finish();
  r.metrics["color"] = a.color.empty() ? nlohmann::json(nullptr) : nlohmann::json(a.color);

  const fs::path dir = a.output;
  MakeFolder(dir);
  SavePng(dir / "preview.png", r.preview);
  WriteFileAtomically(dir / "layers.svg", r.plot_svg);
  WriteFileAtomically(dir / "deposit.csv", r.deposit_csv);
  WriteFileAtomically(dir / "metrics.json", DumpJson(r.metrics, 2) + "\n");
  const auto& c = r.metrics.at("commanded");
  std::string line =
      fmt::format("{}: {} mix commands ({}), {} steps", a.gcode, r.metrics.value("flavor", ""),
                  r.metrics.value("mix_commands", ""), r.metrics.value("steps", 0));
  if (source)
    line += fmt::format(
        "; visible DeltaE76 against the colour source mean {:.2f} (median {:.2f}, "
        "p95 {:.2f}), DeltaE2000 mean {:.2f}",
        r.metrics.value("de76_mean", 0.0), r.metrics.value("de76_median", 0.0),
        r.metrics.value("de76_p95", 0.0), r.metrics.value("de2000_mean", 0.0));
  line +=
      fmt::format("; against its own commanded mixes mean {:.2f} (median {:.2f}, p95 {:.2f})",
                  c.value("de76_mean", 0.0), c.value("de76_median", 0.0), c.value("de76_p95", 0.0));
  std::printf("%s\n", line.c_str());
}

}  // namespace

void RegisterScoreCommand(CLI::App& app) {
  auto args = std::make_shared<ScoreArgs>();
  CLI::App* cmd = app.add_subcommand(
      "score", "Say what a mixed G-code file deposits: its mixes through the nozzle model, scored");
  cmd->add_option("GCODE", args->gcode,
                  "Mixed G-code: Marlin M163/M164, M165, G1 mixing factors or T-codes; "
                  "RepRapFirmware M563/M567 or T-codes")
      ->required();
  cmd->add_option("--color", args->color,
                  "Colour source to score against (as paint's --color); without it the file is "
                  "scored against its own mixes only");
  cmd->add_option("-o,--output", args->output, "Output folder")->required()->check(NonEmptyPath());
  cmd->add_option("--nozzle", args->nozzle,
                  "Nozzle file (mixing and dead volume, mm^3); default: " + DefaultNozzlePath());
  cmd->add_option("--printer", args->printer,
                  "Printer description, a file or the name of one in data/printers (filament, "
                  "flavour for files with T-codes only, RRF tool); default: " +
                      DefaultPrinterPath().string());
  cmd->add_option("--flavor", args->flavor,
                  "marlin or rrf: how to read the mix commands (default: the file's own)");
  cmd->add_option("--visibility", args->visibility,
                  "feature=weight overrides of the visibility weights (repeatable)");
  cmd->add_option("--step-volume", args->step_volume,
                  "Simulation step in mm^3 (default: as paint's, mixing volume / 10, rounded)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--preview-size", args->preview_px, "Side of one preview panel, px")
      ->check(CLI::Range(32, 4096));
  AddCommonOptions(cmd, args->common);
  cmd->callback([args] {
    ApplyThreads(args->common.threads);
    OutputTransaction outputs;  // every file of the score, or none
    RunScore(*args);
    outputs.Commit();
  });
}

}  // namespace fusedep::cli
