// Painting a sliced object: read toolpath -> equal-volume steps -> targets from a colour source ->
// gamut inverse -> a planner (with the steps' visibility weights) -> simulated deposit -> scores,
// preview, plot -> the painted G-code. The command line only loads inputs and writes outputs.
#pragma once
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "color/gamut.h"
#include "control/controller.h"
#include "image/image.h"
#include "paint/color_source.h"
#include "paint/nozzle_units.h"
#include "paint/paint_writer.h"
#include "paint/resample.h"
#include "paint/toolpath.h"
#include "paint/visibility.h"

namespace fusedep {

struct PaintSettings {
  std::string planner = "delay";       // the controller whose plan is written
  std::vector<std::string> baselines;  // planned and scored besides it (metrics and plot only)
  ControllerOptions controller;
  Visibility visibility = DefaultVisibility();
  double step_volume = 0;  // mm^3 wanted; 0: the nozzle's mixing volume / 10 (StepVolume rounds)
  double merge_tolerance = 0.01;
  MixDialect dialect;
  double filament_diameter = 1.75;  // mm
  int preview_px = 360;             // side of one preview panel
  int threads = 0;
};

// The planner's job for resampled steps: targets (T x 3 CIELAB), inverses (T x N) and the steps'
// visibility as the job's weights, so a planner may use hidden steps to change the mix.
Job MakePaintJob(const PaintSteps& steps, std::vector<float> target_lab, Mixtures inverse,
                 const KubelkaMunk& km, const NozzleParams& nozzle);

// The steps' colours gamut-mapped (the targets: CIELAB, sRGB and inverse mixtures, T rows).
GamutMapped MapStepTargets(const PaintSteps& steps, const GamutMap& gamut, int threads);

// A command sequence scored on the visible steps (weight > 0): means, medians and 95th
// percentiles weighted by the weights (a weighted percentile q is the smallest error whose
// cumulative weight reaches q of the total). `paint` scores each planner's plan with it and
// `score` a file's own mixes, so both report the same figures for the same commands.
struct PaintScore {
  std::string planner;  // what was scored (a planner's name; score: "source", "commanded")
  double de76_mean = 0, de76_median = 0, de76_p95 = 0;
  double de2000_mean = 0, de2000_median = 0, de2000_p95 = 0;
  std::vector<double> layer_de76;  // per layer: weighted mean over its visible steps (NaN: none)
  std::vector<float> step_de76;    // per step, seen or not
  double plan_seconds = 0;
  std::vector<float> deposit_srgb;  // T x 3
  Mixtures commands;
};
// Simulates the commands through the nozzle and scores the deposit against the job's targets.
PaintScore ScorePlan(const Job& job, const PaintSteps& steps, Mixtures commands,
                     std::string planner, int layers);
// The score's error fields as metrics.json names them: de76_mean, de76_median, de76_p95,
// de2000_mean, de2000_median, de2000_p95 (null where not finite).
nlohmann::json VisibleErrorJson(const PaintScore& score);

// Adds the fields of the steps and the nozzle that paint's and score's metrics.json share: steps,
// visible_steps, step_volume_mm3 and nozzle (name, volumes, per-step xi and delay_steps).
void AddStepFields(nlohmann::json& metrics, const PaintSteps& steps, const VolumeNozzle& nozzle,
                   const NozzleParams& step_nozzle);

// The preview's second view: from the front-left, above (towards the viewer).
inline constexpr std::array<double, 3> kObliqueView = {-0.6, -0.8, 0.55};
// Path length over feed rate, every move (s).
double PrintSeconds(const Toolpath& path);

struct PaintResult {
  std::string gcode;
  Image preview;
  nlohmann::json metrics;
  std::string plot_svg;
};

using PaintProgressFn = std::function<void(const std::string& stage, double fraction)>;

// The whole pipeline. Throws Error for bad settings or input.
PaintResult Paint(const Toolpath& path, const ColorSource& source, const GamutMap& gamut,
                  const std::vector<std::string>& material_names, const VolumeNozzle& nozzle,
                  const PaintSettings& settings, const PaintProgressFn& progress = {});

// The per-layer DeltaE plot: one line per score, layer on x, mean visible CIEDE76 on y.
std::string LayerPlotSvg(const std::vector<PaintScore>& scores);

}  // namespace fusedep
