// `fusedep print IMAGE -o DIR`: parses the options, runs the print job (run/print_job.h) and
// prints its result.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <memory>

#include "cli/common.h"
#include "cli/printers.h"
#include "paint/nozzle_units.h"
#include "print/printer.h"
#include "run/print_job.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep::cli {
namespace {

void ShowPrint(const run::PrintOptions& a, const run::PrintResult& r) {
  fmt::print(
      "{}: {} controller, {}x{} px: PSNR {:.2f} dB, SSIM {:.4f}, DeltaE76 {:.2f}, "
      "DeltaE2000 {:.2f} ({:.2f} s)\n",
      a.output, a.planner, r.width, r.height, r.psnr, r.ssim, r.de76, r.de2000, r.seconds);
  if (r.strata > 0)
    fmt::print("  {} strata: print time x {}, {} purge{}; {}\n", r.strata, r.strata, r.strata - 1,
               r.strata == 2 ? "" : "s", r.strata_note);
  fmt::print("  wrote target.png, {}print.png, {}\n", r.strata > 0 ? "target-cmy.png, " : "",
             fmt::join(r.files, ", "));
}

// --nozzle FILE: the nozzle in volumes (a fitted one from `fusedep calibrate fit`) as the
// per-pixel xi and delay of the printer's pixel (pitch x line width x layer height).
void ApplyNozzleFile(run::PrintOptions& a, const std::string& file) {
  const VolumeNozzle volumes = LoadVolumeNozzle(file);
  const PrinterDescription printer = run::LoadPrinterOption(a.printer);
  const NozzleParams p =
      PixelNozzle(volumes, printer.pixel_pitch, printer.line_width, printer.layer_height);
  a.nozzle.xi = p.xi;
  a.nozzle.delay = p.delay;
  if (!volumes.default_mixture.empty()) a.nozzle.default_mixture = volumes.default_mixture;
}

}  // namespace

void RegisterPrintCommand(CLI::App& app) {
  auto args = std::make_shared<run::PrintOptions>();
  args->planner = kDefaultController;
  CLI::App* cmd = app.add_subcommand(
      "print", "Plan the feed rates for an image, simulate and score the print, write G-code");
  cmd->add_option("IMAGE", args->image, "Target image (PNG or JPEG)")->required();
  cmd->add_option("-o,--output", args->output, "Output folder")
      ->capture_default_str()
      ->check(NonEmptyPath());
  cmd->add_option("--controller", args->planner,
                  "learned, optimal, delay, naive, sublayer or sublayer-superposed (see README). "
                  "sublayer is the stratified CMY baseline of Song et al. 2019: it needs cyan, "
                  "magenta and yellow in the materials, maps the image into their gamut and "
                  "writes target-cmy.png, strata.json and thickness.csv instead of feedrates.csv "
                  "(docs/sublayer.md); sublayer-superposed plans its thicknesses under the "
                  "superposition model the strata are seen with")
      ->capture_default_str();
  cmd->add_option("--width", args->width, "Print at this width in pixels (default: the image's)")
      ->check(PixelSize());
  cmd->add_option("--printer", args->printer,
                  PrinterOptionHelp("geometry, speeds, bed, start and end code, materials file"));
  cmd->add_option("--gcode-flavor", args->gcode_flavor,
                  "marlin or rrf: overrides the printer file's gcode_flavor");
  AddMarlinMixingOption(cmd, args->marlin_mixing);
  AddNozzleOptions(cmd, args->nozzle);
  auto nozzle_file = std::make_shared<std::string>();
  CLI::Option* nozzle_opt = cmd->add_option(
      "--nozzle", *nozzle_file,
      "Nozzle file in volumes (mm^3; e.g. from `fusedep calibrate fit`), taken at the printer's "
      "pixel (pitch x line width x layer height) instead of --xi and --delay");
  nozzle_opt->excludes("--xi")->excludes("--delay");
  AddControllerOptions(cmd, args->planner_options);
  AddCommonOptions(cmd, args->common);
  cmd->callback([args, nozzle_file] {
    if (!nozzle_file->empty()) ApplyNozzleFile(*args, *nozzle_file);
    TerminalReport report;
    OutputTransaction outputs;  // every file of the print, or none
    ApplyThreads(args->common.threads);
    const run::PrintResult r = run::RunPrint(*args, report.callbacks());
    ShowPrint(*args, r);
    outputs.Commit();
  });
}

}  // namespace fusedep::cli
