// `fusedep calibrate ...`: measuring a real printer, one subcommand per part (docs/calibrate-*.md).
#include "cli/common.h"

namespace fusedep::cli {

void RegisterCalibrateCommand(CLI::App& app) {
  CLI::App* calibrate = app.add_subcommand(
      "calibrate", "Calibrate to a real printer: print a test, measure it, fit the model's files");
  calibrate->require_subcommand(1);
  RegisterCalibrateColors(*calibrate);
}

}  // namespace fusedep::cli
