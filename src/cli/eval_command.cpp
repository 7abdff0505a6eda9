// `fusedep eval --images DIR --controllers LIST -o OUT`: parses the options, runs the eval job
// (run/eval_job.h), prints the table and what was written or left out.
#include <fmt/format.h>

#include <cstdio>
#include <memory>

#include "cli/common.h"
#include "cli/printers.h"
#include "run/eval_job.h"
#include "util/files.h"

namespace fusedep::cli {

namespace {

// Exit status when the evaluation ran but left something out (a file that is not a colour
// image, an unavailable controller, a controller that failed on an image). Documented in the
// command's help and README.md.
constexpr int kExitSkipped = 3;

void ShowEval(const run::EvalOptions& a, const run::EvalResult& r) {
  fmt::print("{}\n", r.table);
  fmt::print("{}: wrote results.json, table.md, index.html and {} figure{} in figures/\n", a.output,
             r.figures, r.figures == 1 ? "" : "s");
  std::fflush(stdout);  // the note comes after the table, also when both go to one file
  if (r.skipped > 0)
    fmt::print(stderr, "eval: {} thing{} left out (see above); exit status {}\n", r.skipped,
               r.skipped == 1 ? "" : "s", kExitSkipped);
}

}  // namespace

void RegisterEvalCommand(CLI::App& app) {
  auto args = std::make_shared<run::EvalOptions>();
  CLI::App* cmd = app.add_subcommand(
      "eval",
      "Print every image of a folder with each controller; write results.json, table.md (the "
      "paper's Table I), figures and index.html");
  cmd->footer(fmt::format(
      "Exit status: 0 when everything asked for was evaluated; {} when the evaluation ran but "
      "left something out (a file that is not a colour image, an unavailable controller, a "
      "controller that failed on an image; each is reported); 1 on an error (nothing usable to "
      "evaluate, a bad option).",
      kExitSkipped));
  cmd->add_option("--images", args->images,
                  "Folder of images (PNG or JPEG); LICENSE* and README* files are ignored")
      ->required();
  cmd->add_option("--controllers", args->planners,
                  "Comma-separated controllers, e.g. "
                  "naive,delay,optimal,learned,sublayer,sublayer-superposed")
      ->required();
  cmd->add_option("-o,--output", args->output, "Output folder")->required()->check(NonEmptyPath());
  cmd->add_option("--width", args->width, "Print every image at this width (default: its own)")
      ->check(PixelSize());
  cmd->add_option("--run", args->run,
                  "Training run folder (with curve.svg) whose curves the page shows");
  cmd->add_option("--printer", args->printer,
                  PrinterOptionHelp("its materials file, and its layer height: the sublayer "
                                    "strata's total, and translucent beads"));
  cmd->add_flag("--cmy-copies", args->cmy_copies,
                "Also evaluate a copy of each image mapped into the gamut of the materials' cyan, "
                "magenta and yellow (named NAME-cmy): images the sublayer method can reach");
  cmd->add_option("--inset", args->inset,
                  "Side in px of the zoomed region (default: a fifth of the smaller side)")
      ->check(PixelSize());
  AddNozzleOptions(cmd, args->nozzle);
  AddControllerOptions(cmd, args->planner_options);
  AddCommonOptions(cmd, args->common);
  cmd->callback([args] {
    TerminalReport report;
    OutputTransaction outputs;  // the report's files, all or none
    ApplyThreads(args->common.threads);
    const run::EvalResult r = run::RunEval(*args, report.callbacks());
    ShowEval(*args, r);
    outputs.Commit();
    if (r.skipped > 0) throw CLI::RuntimeError(kExitSkipped);
  });
}

}  // namespace fusedep::cli
