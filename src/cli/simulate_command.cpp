// `fusedep simulate FEEDRATES.csv -o CANVAS.png`: what a command sequence prints.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <optional>

#include "cli/common.h"
#include "cli/printers.h"
#include "color/superposition.h"
#include "print/bead_appearance.h"
#include "print/feedrates.h"
#include "print/printer.h"
#include "print/simulate.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep::cli {

namespace {

namespace fs = std::filesystem;

struct SimulateArgs {
  std::string feedrates, output;
  std::string printer;  // a profile or a file; empty: DefaultPrinterPath() (its layer height and
                        // materials file)
  NozzleParams nozzle;
  CommonOptions common;
};

void RunSimulate(const SimulateArgs& a) {
  ApplyThreads(a.common.threads);
  const PrinterDescription printer = run::LoadPrinterOption(a.printer);
  const Materials materials = run::LoadMaterialsFor(a.common.materials, printer);
  CheckNozzle(a.nozzle, materials);
  const std::string text = ReadFile(a.feedrates, kMaxFeedRatesBytes);
  // A sublayer print (strata.json, thickness.csv) has no command sequence to run through the
  // nozzle: its print.png is already its simulation (docs/sublayer.md).
  const bool strata_json = text.find("\"thickness_file\"") != std::string::npos;
  if (strata_json || text.rfind("row,col,stratum", 0) == 0)
    throw Error(fmt::format(
        "{}: this is a sublayer plan ({}), not feed rates; simulate runs a command sequence "
        "through the nozzle, while a sublayer print has one constant mix per stratum and its "
        "appearance is the print.png that `fusedep print --controller sublayer` wrote",
        a.feedrates, strata_json ? "strata.json" : "thickness.csv"));
  const FeedRates rates = ParseFeedRates(text, a.feedrates);
  if (rates.materials != materials.Names())
    throw Error(fmt::format("{}: columns {} do not match the materials of {} ({})", a.feedrates,
                            fmt::join(rates.materials, ","), materials.source,
                            fmt::join(materials.Names(), ",")));
  const Path path = Path::Serpentine(rates.width, rates.height);
  const KubelkaMunk km(materials);
  // Beads are seen as `print` sees them: opaque, or translucent at the printer's layer height.
  std::optional<Superposition> translucent;
  double layer_height = 0;
  if (materials.optics.translucent_beads) {
    translucent.emplace(km, materials.optics);
    layer_height = printer.layer_height;
  }
  const BeadView view{translucent ? &*translucent : nullptr, layer_height};
  SavePng(a.output, QuantizeSrgb(SimulatedSrgb(path, rates.commands, km, a.nozzle, view),
                                 rates.width, rates.height));
  fmt::print("{}: {}x{} px simulated from {} (xi {}, delay {})\n", a.output, rates.width,
             rates.height, a.feedrates, a.nozzle.xi, a.nozzle.delay);
}

}  // namespace

void RegisterSimulateCommand(CLI::App& app) {
  auto args = std::make_shared<SimulateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "simulate", "Simulate a feed-rate CSV (as `print` writes it) through the nozzle model");
  cmd->add_option("FEEDRATES", args->feedrates, "Feed-rate CSV: step,row,col,<materials...>")
      ->required();
  cmd->add_option("-o,--output", args->output, "Canvas PNG to write")
      ->required()
      ->check(NonEmptyPath());
  cmd->add_option("--printer", args->printer,
                  PrinterOptionHelp("its materials file, and its layer height when the "
                                    "materials file says the beads are translucent"));
  AddNozzleOptions(cmd, args->nozzle);
  AddCommonOptions(cmd, args->common);
  cmd->callback([args] {
    OutputTransaction outputs;
    RunSimulate(*args);
    outputs.Commit();
  });
}

}  // namespace fusedep::cli
