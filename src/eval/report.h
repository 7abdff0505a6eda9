// Evaluation reports: the scores of one print, their means and spreads per controller,
// results.json, the paper's Table I as Markdown, and the HTML page that shows it all.
//
// An evaluation prints every image of a set with every controller (`fusedep eval`). This file
// is the part that needs no printer: it takes the scores, aggregates them and writes them out,
// so the arithmetic is testable on hand-made numbers.
//
// Statistics. Each controller's mean and standard deviation of a metric are over the images it
// printed. The standard deviation is the *sample* one (divides by n - 1): the evaluation images
// are a sample of the images a user might print, and the spread is reported as an estimate of
// the spread over such images (Bessel's correction makes the variance estimate unbiased; with
// 20 images it is 2.6 % larger than the population form). The paper's Table I does not say which
// it used. Non-finite values (the PSNR of a perfect print is +infinity; SSIM is undefined for a
// print under 11 px) are left out of both and not counted.
#pragma once
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "image/image.h"

namespace fusedep {

// The four scores of a print against its target (DESIGN.md, "Canvas and quality").
struct Scores {
  double psnr = 0;    // dB, data range 1
  double ssim = 0;    // NaN when the print is under 11 px on a side
  double de76 = 0;    // mean CIEDE76
  double de2000 = 0;  // mean CIEDE2000
};

// Scores `print` against `target`, both 8-bit sRGB divided by 255 (eval/metrics.h): exactly how
// `fusedep print` scores target.png against print.png. Throws Error if the sizes differ.
Scores ScoreImages(const Image& target, const Image& print);
// {"psnr", "ssim", "de76", "de2000"}, each null where it is not finite.
nlohmann::json ScoresJson(const Scores& s);

// Mean and sample standard deviation of the finite values of a sample (see above).
struct Stat {
  double mean = std::numeric_limits<double>::quiet_NaN();  // NaN when n = 0
  double std = std::numeric_limits<double>::quiet_NaN();   // NaN when n < 2
  int n = 0;                                               // finite values used
};
Stat MeanStd(std::span<const double> values);

// One controller's print of one image.
struct ControllerRun {
  std::string controller;
  Scores scores;
  double seconds = 0;       // the controller's stage: plan, simulate and score
  double plan_seconds = 0;  // planning alone
  // The same print against the image mapped into the CMY gamut (cyan, magenta and yellow of the
  // materials alone): the sublayer method's own target, for a comparison on its terms. Empty
  // when the materials have no cyan, magenta and yellow.
  std::optional<Scores> cmy_scores;
  int time_factor = 1;  // print time relative to one pass over the layer
  int purges = 0;       // purges of the nozzle between passes
  // What a controller reports beyond the scores (the sublayer plan's costs and CMY gamut
  // mapping); written under "details" in results.json when not null.
  nlohmann::json details;
};

// A file or controller that was asked for and left out, and why.
struct Skipped {
  std::string name;
  std::string reason;
};

// One image of an evaluation.
struct ImageEval {
  std::string name;  // unique within the evaluation, safe in file names (the file's stem)
  std::string file;  // the image file as given
  int width = 0, height = 0;
  std::vector<ControllerRun> runs;  // in the evaluation's controller order
  std::vector<Skipped> failures;    // controllers that failed on this image
  std::string strip_figure;         // paths relative to the output folder; empty: none
  std::string error_figure;
  double error_scale = 0;  // the DeltaE76 at the top of the error maps' colour scale
};

// A controller's aggregate over the images it printed.
struct ControllerSummary {
  std::string controller;
  int images = 0;
  Stat psnr, ssim, de76, de2000, seconds;
  Stat cmy_psnr, cmy_ssim, cmy_de76;  // against the CMY target (ControllerRun::cmy_scores)
  Stat time_factor, purges;
};

// A whole evaluation.
struct EvalReport {
  std::vector<std::string> controllers;  // that ran, in the order asked for
  std::vector<ImageEval> images;
  std::vector<Skipped> skipped_files;            // images folder entries not evaluated
  std::vector<Skipped> unavailable_controllers;  // asked for but not available
  int width = 0;                                 // --width (0: each image's own)
  nlohmann::json settings;   // how it was run (materials, nozzle, options), recorded as given
  std::string curve_figure;  // a training run's curve, relative to the output folder; or empty
  std::string run_dir;       // the training run it came from
};

// Per controller of report.controllers, in that order: the statistics over the images that
// controller printed (failures excluded).
std::vector<ControllerSummary> Summarize(const EvalReport& report);

// Per-image comparison of a controller with a baseline over the images both printed: on how many
// it is at least as good on PSNR, on SSIM (images with an SSIM only), on mean CIEDE76, and on
// all three at once. A tie counts as at least as good.
struct WinCount {
  std::string controller, baseline;
  int images = 0;  // printed by both
  int psnr = 0, ssim = 0, ssim_images = 0, de76 = 0, all = 0;
};
WinCount CountWins(const EvalReport& report, const std::string& controller,
                   const std::string& baseline);

// results.json: settings, per image and controller the scores and seconds, per controller the
// mean, std and n of each, and the skipped files and controllers. Non-finite numbers are null.
nlohmann::json ResultsJson(const EvalReport& report);

// table.md: the paper's Table I layout (method, PSNR, SSIM, PSNR std, SSIM std) with mean
// CIEDE76, CIEDE2000, PSNR / SSIM / CIEDE76 against the CMY target, time factor, purges, seconds
// and image count added, then (when delay ran) every other controller's per-image win counts
// against delay (CountWins), then PSNR / SSIM per image against each target.
std::string TableMarkdown(const EvalReport& report);

// index.html: one self-contained page (inline CSS, no script, nothing from the network; images
// referenced by relative paths) with the table, the per-image scores, the figures and, when
// report.curve_figure is set, the training curve.
std::string ReportHtml(const EvalReport& report);

}  // namespace fusedep
