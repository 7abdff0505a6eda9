// The printer options every command that writes G-code shares: --printer (a profile's name or a
// file), --marlin-mixing, the files a profile names, and `fusedep printers`, which lists the
// profiles.
#pragma once
#include <CLI/CLI.hpp>
#include <string>

#include "print/printer.h"

namespace fusedep::cli {

// The help text of --printer: `what` it is used for, then how it is named.
std::string PrinterOptionHelp(const std::string& what);

// Adds --marlin-mixing m163|m165|g1 (overrides the printer file's marlin_mixing).
void AddMarlinMixingOption(CLI::App* cmd, std::string& mode);

// The nozzle file of a command: `nozzle` (--nozzle) when given, else the printer's, else the
// shipped guess (data/nozzles/default.json).
std::string NozzlePathFor(const std::string& nozzle, const PrinterDescription& printer);

// How a printer's firmware gets its mixes, in words ("Marlin M163/M164", "RepRapFirmware M567
// P0", ...).
std::string FirmwareSummary(const PrinterDescription& printer);

// `fusedep printers`: one line per shipped profile (name, inputs, firmware, bed, filament,
// materials, nozzle, description).
void RegisterPrintersCommand(CLI::App& app);

}  // namespace fusedep::cli
