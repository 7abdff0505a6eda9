// The print job: load an image, gamut-map it, plan it with a planner from the registry,
// simulate and score the print, and write target.png, print.png, the plan's files, print.gcode
// and metrics.json (README "print"). A function of its options that returns what it did; it
// reports through Callbacks and never prints.
#pragma once
#include <string>
#include <vector>

#include "control/controller.h"
#include "eval/report.h"
#include "image/image.h"
#include "print/nozzle.h"
#include "run/common.h"

namespace fusedep::run {

struct PrintOptions {
  std::string image;
  std::string output = "out";
  std::string planner;  // a name of PlannerNames()
  int width = 0;
  std::string printer;        // a profile's name or a file; empty: DefaultPrinterPath()
  std::string gcode_flavor;   // empty: the printer file's
  std::string marlin_mixing;  // empty: the printer file's marlin_mixing
  NozzleParams nozzle;
  ControllerOptions planner_options;
  CommonOptions common;
};

struct PrintResult {
  int width = 0, height = 0;
  double psnr = 0, ssim = 0, de76 = 0, de2000 = 0;
  Scores scores;
  double seconds = 0, plan_seconds = 0;
  Image target, print;                // target.png and print.png
  std::vector<std::string> files;     // the other files written, in order
  int strata = 0;                     // a stratified plan's strata (0 for a command sequence)
  std::string strata_note;            // stratified: how many pixels were out of the CMY gamut
  std::vector<std::string> warnings;  // the planner's, also passed to Callbacks::warning
};

// Runs the whole print job and writes its outputs into options.output (each file atomically,
// after everything has been computed; the caller commits them: util/files.h OutputTransaction).
// Metrics compare target.png with print.png. Progress: the tasks "gamut table" and "plan".
PrintResult RunPrint(const PrintOptions& options, const Callbacks& callbacks = {});

}  // namespace fusedep::run
