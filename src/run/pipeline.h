// The two stages every print goes through, shared by the print and eval jobs so that both compute
// the same numbers: PrepareTarget once per image (gamut map, the job in path order), PrintTarget
// once per planner (plan, simulate or render, score).
#pragma once
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>

#include "color/gamut.h"
#include "color/layer_optics.h"
#include "color/superposition.h"
#include "control/controller.h"
#include "control/sublayer_planner.h"
#include "eval/report.h"
#include "image/image.h"
#include "print/bead_appearance.h"
#include "print/path.h"
#include "run/common.h"

namespace fusedep::run {

// An image as a source of jobs: the serpentine over it, and the job in path order (every weight
// 1: each pixel of an image counts the same).
struct PreparedTarget {
  Image source;                // the image at its print size, before gamut mapping
  std::unique_ptr<Path> path;  // the serpentine over the image (on the heap: `image` points to it)
  Image target;                // target.png: the gamut-mapped image, 8-bit sRGB
  // The planners' job: the gamut map's Kubelka-Munk model (the map must outlive it), the
  // nozzle, and in path order the gamut-mapped colours, their inverse mixtures and the weights.
  Job job;
  ImageSource image;  // source and path, for planners that plan per pixel
  // How the print is seen: opaque beads, or translucent ones of the layer height (null: opaque).
  std::unique_ptr<Superposition> translucent;
  double layer_height_mm = 0;
  BeadView view() const { return {translucent.get(), layer_height_mm}; }
};
// Gamut-maps an image (already at its print size) and puts it in path order. The beads are seen
// translucent, layer_height_mm thick over the substrate, when `optics` says so. Returned on the
// heap: the job's image source points into it.
std::unique_ptr<PreparedTarget> PrepareTarget(Image source, const GamutMap& gamut,
                                              const NozzleParams& nozzle, const LayerOptics& optics,
                                              double layer_height_mm);

// A stratified print's scores and diagnostics beyond the common scores.
struct StrataScores {
  Scores cmy_scores;  // print vs the CMY target
  // CIEDE76 of the strata seen under the linear model against the linear model's colour of each
  // pixel's mixture w(t): the linear plan's own accuracy, zero up to round-off (not for the
  // superposed variant, which moves the thicknesses).
  double linear_error_max = 0, linear_error_mean = 0;
  // Mean CIEDE76 between the CMY target and the linear model's colour of w(t): how far the
  // linear model's idea of the target is from the true one.
  double linear_shift_mean = 0;
  // Mean CIEDE76 against the CMY target (before 8-bit rounding) of the print as the model it was
  // planned with sees it (the linear one, or the superposition one for the variant), and as the
  // superposition model sees it.
  double planning_de76_mean = 0, superposition_de76_mean = 0;
};

struct PrintedTarget {
  PrintPlan plan;  // the commands (path order), or the strata
  Image print;     // print.png: the simulated deposit (or the strata superposed), 8-bit sRGB
  Scores scores;   // print vs target (ScoreImages)
  std::optional<StrataScores> strata;  // a stratified plan's own scores
  double plan_seconds = 0, simulate_seconds = 0, score_seconds = 0;
};
// Plans the target with a (prepared) planner, simulates the print (or renders the strata) and,
// unless `score` is false (the caller then calls ScoreTarget itself, e.g. while it writes the
// other outputs), scores it against the target. A stratified plan is always scored here.
PrintedTarget PrintTarget(const PreparedTarget& target, Planner& planner,
                          const ControllerProgressFn& progress = {}, bool score = true);
// Fills printed.scores (and a stratified plan's scores) and printed.score_seconds.
void ScoreTarget(const PreparedTarget& target, PrintedTarget& printed);

// A stratified plan's costs and diagnostics, as metrics.json and results.json report them.
nlohmann::json StrataDetails(const StratifiedPlan& strata, const StrataScores& scores,
                             const NozzleParams& nozzle);

// The context planners are prepared with: the materials, the printer's layer height, and gamut
// tables through LoadGamut (with these options and callbacks).
PlanContext MakePlanContext(const Materials& materials, double layer_height_mm,
                            const CommonOptions& options, const Callbacks& callbacks,
                            std::function<void(const std::string&, double)> stage = {});

}  // namespace fusedep::run
