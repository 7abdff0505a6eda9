// The eval job: print every image of a folder with each planner asked for, score the prints
// against the gamut-mapped target (and the CMY one), and write results.json, table.md, figures
// and index.html (README "eval"). It reports through Callbacks and never prints.
#pragma once
#include <string>
#include <vector>

#include "control/controller.h"
#include "eval/report.h"
#include "print/nozzle.h"
#include "run/common.h"

namespace fusedep::run {

struct EvalOptions {
  std::string images;
  std::string output;
  std::string planners;  // comma-separated names of PlannerNames()
  std::string run;       // a training run folder whose curve.svg the page shows; may be empty
  int width = 0;
  int inset = 0;            // side of the zoomed region in px; 0: a fifth of the smaller side
  std::string printer;      // a profile or a file; empty: DefaultPrinterPath() (its layer height)
  bool cmy_copies = false;  // also evaluate each image's CMY-mapped copy
  NozzleParams nozzle;
  ControllerOptions planner_options;
  CommonOptions common;
};

struct EvalResult {
  EvalReport report;
  std::string table;  // table.md
  int figures = 0;    // written into figures/
  // Things left out: files that are not colour images, planners this build cannot make or
  // prepare, planners that failed on an image (each also reported through Callbacks::message).
  int skipped = 0;
};

// Runs the evaluation and writes its files into options.output (each atomically; the caller
// commits them). An unknown planner name or nothing usable to evaluate is an Error. Progress:
// the tasks "gamut table" and "eval" (prints done of all prints).
EvalResult RunEval(const EvalOptions& options, const Callbacks& callbacks = {});

// The names of a comma-separated list; Error for an empty or repeated name.
std::vector<std::string> ParsePlannerList(const std::string& list);

}  // namespace fusedep::run
