// `fusedep calibrate`: measuring a real printer, one subcommand per step (the nozzle test plate,
// its rendered scan and the fit from a scan; the swatch chart and the fit of the materials from
// measured swatches; docs/calibrate-nozzle.md, docs/calibrate-colors.md).
#include "cli/common.h"

namespace fusedep::cli {

void RegisterCalibrateCommand(CLI::App& app) {
  CLI::App* calibrate = app.add_subcommand(
      "calibrate", "Measure a real printer: test prints to write, scans and readings to fit");
  calibrate->require_subcommand(1);
  RegisterCalibrateNozzle(*calibrate);
  RegisterCalibrateColors(*calibrate);
}

}  // namespace fusedep::cli
