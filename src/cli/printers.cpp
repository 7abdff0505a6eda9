// The printer options and `fusedep printers` (cli/printers.h).
#include "cli/printers.h"

#include <fmt/format.h>

#include "paint/nozzle_units.h"
#include "run/common.h"
#include "util/error.h"

namespace fusedep::cli {

std::string PrinterOptionHelp(const std::string& what) {
  return fmt::format(
      "Printer: a profile's name (`fusedep printers` lists them, e.g. a20m) or a printer file "
      "(JSON){}; default: {}",
      what.empty() ? "" : " (" + what + ")", run::DefaultPrinterPath().string());
}

void AddMarlinMixingOption(CLI::App* cmd, std::string& mode) {
  cmd->add_option("--marlin-mixing", mode,
                  "How Marlin gets each mix: m163 (M163 per input + M164, plain "
                  "MIXING_EXTRUDER), m165 or g1 (both need DIRECT_MIXING_IN_G1); overrides the "
                  "printer file's marlin_mixing");
}

std::string NozzlePathFor(const std::string& nozzle, const PrinterDescription& printer) {
  if (!nozzle.empty()) return nozzle;
  const std::filesystem::path own = PrinterDataFile(printer, "nozzles");
  return own.empty() ? DefaultNozzlePath() : own.string();
}

std::string FirmwareSummary(const PrinterDescription& p) {
  if (p.flavor == GcodeFlavor::kRrf) return fmt::format("RepRapFirmware M567 P{}", p.rrf_tool);
  std::string s;
  switch (p.marlin_mixing) {
    case MarlinMixing::kM163:
      s = p.marlin_vtool >= 0 ? fmt::format("Marlin M163/M164 S{}", p.marlin_vtool)
                              : "Marlin M163/M164";
      break;
    case MarlinMixing::kM165:
      s = "Marlin M165 (DIRECT_MIXING_IN_G1)";
      break;
    case MarlinMixing::kG1:
      s = "Marlin G1 factors (DIRECT_MIXING_IN_G1)";
      break;
  }
  return p.mix_units == MixUnits::kPercent ? s + ", percent" : s;
}

namespace {

void ListPrinters() {
  const auto profiles = PrinterProfiles();
  if (profiles.empty())
    throw Error(fmt::format("no printer profiles in {}", DataFile("printers").string()));
  fmt::print("{:<12} {:>6}  {:<40} {:<11} {:<9} {:<12} {:<8} {}\n", "name", "inputs", "firmware",
             "bed (mm)", "filament", "materials", "nozzle", "description");
  for (const auto& [name, path] : profiles) {
    const PrinterDescription p = LoadPrinter(path);
    const std::string bed =
        p.bed_size ? fmt::format("{:g} x {:g}", (*p.bed_size)[0], (*p.bed_size)[1]) : "-";
    fmt::print("{:<12} {:>6}  {:<40} {:<11} {:<9} {:<12} {:<8} {}\n", name,
               p.inputs > 0 ? std::to_string(p.inputs) : "any", FirmwareSummary(p), bed,
               fmt::format("{:g} mm", p.filament_diameter),
               p.materials.empty() ? "(default)" : p.materials,
               p.nozzle.empty() ? "(default)" : p.nozzle, p.name);
  }
}

}  // namespace

void RegisterPrintersCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "printers",
      "List the shipped printer profiles (name for --printer, inputs, firmware, bed, filament, "
      "materials and nozzle files)");
  cmd->callback([] { ListPrinters(); });
}

}  // namespace fusedep::cli
