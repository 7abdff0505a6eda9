// `fusedep calibrate`: the calibration subcommands (nozzle test plate and fit, swatch chart and
// fit).
#include "cli/common.h"

namespace fusedep::cli {

void RegisterCalibrateCommand(CLI::App& app) {
  CLI::App* calibrate = app.add_subcommand(
      "calibrate", "Measure a real printer: test prints to write, scans and readings to fit");
  calibrate->require_subcommand(1);
  RegisterCalibrateNozzle(*calibrate);
}

}  // namespace fusedep::cli
