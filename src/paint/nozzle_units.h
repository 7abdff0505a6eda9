// The mixing nozzle in physical units: the chamber mixes by extruded volume, and the paper's
// eq. 2 (print/nozzle.h) is its exact sampling at steps of equal volume.
//
// Model (DESIGN.md, "Real printers"). Let v be the melt volume extruded so far (mm^3) and u(v)
// the commanded mix of the filament entering at v. The chamber of mixing volume V_mix is a
// stirred tank behind a dead (plug-flow) volume V_dead between the inputs and the chamber:
//
//     dM/dv = (u(v - V_dead) - M(v)) / V_mix
//
// With u piecewise constant over steps of volume dv, the chamber at the end of each step is
// exactly eq. 2 with
//
//     xi = 1 - exp(-dv / V_mix),   n = V_dead / dv   (steps of delay)
//
// n is an integer only for some dv: StepVolume picks the step volume nearest a requested one that
// makes n an integer (dv = V_dead / n), so the sampling is exact. An image pixel of the print
// pipeline is a step of pitch x line_width x layer_height mm^3 (PixelStepVolume), so one nozzle
// file drives both pipelines (PixelNozzle); the paper's xi 0.6 and n 5 at a 0.4 x 0.4 x 0.2 mm
// pixel (0.032 mm^3) are V_mix = 0.0349 mm^3 and V_dead = 0.16 mm^3 (FromStepNozzle).
//
// Travel moves extrude nothing and do not advance v: the chamber holds its contents. A retraction
// pulls filament back by the inputs and the following unretraction pushes the same filament in
// again, so neither advances v (toolpath.h); only material that leaves the nozzle does.
//
// Nozzle file (JSON, comments allowed; data/nozzles/default.json is a commented example):
//   key              type              unit   default   meaning
//   mixing_volume    number > 0        mm^3   required  V_mix, the stirred chamber
//   dead_volume      number >= 0       mm^3   required  V_dead, inputs to chamber (plug flow)
//   default_mixture  [number] on the   -      uniform   chamber contents before the print
//                    simplex
//   name             string            -      ""        shown in outputs
//   notes            string/[string]   -      ""        free text; ignored
//   provenance       any JSON          -      absent    where a fitted file came from (fusedep
//                                                       calibrate fit: the scan's hash, the fit's
//                                                       figures); ignored
// Any other key is an error. Volumes are at most kMaxNozzleVolume mm^3.
#pragma once
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "print/nozzle.h"

namespace fusedep {

inline constexpr double kMaxNozzleVolume = 1.0e4;  // mm^3: far above any hotend's melt zone

// The most steps of equal volume that one simulation or plan may cut a print into (paint's plan,
// calibrate's rendered plate). It is checked after every conversion that sets the step (the
// requested step, StepVolume's rounding to the dead volume, the filament or bead area), so no
// option or file can make a step count, and with it the memory, unbounded: at this count paint's
// arrays take about 1.5 GiB for five materials (README, "Limits").
inline constexpr std::int64_t kMaxVolumeSteps = 4'000'000;

struct VolumeNozzle {
  std::string name;
  double mixing_volume = 5.0;           // mm^3
  double dead_volume = 8.0;             // mm^3
  std::vector<double> default_mixture;  // empty: uniform
};

// From parsed JSON; `source` names it in errors. Throws Error naming the field.
VolumeNozzle VolumeNozzleFromJson(const nlohmann::json& json, const std::string& source);
// Reads a nozzle file (at most kMaxJsonFileBytes); errors name the file.
VolumeNozzle LoadVolumeNozzle(const std::string& path);
// The shipped guess, data/nozzles/default.json.
std::string DefaultNozzlePath();

// Per-step parameters at step volume dv > 0: xi = 1 - exp(-dv / V_mix), n = round(V_dead / dv).
NozzleParams StepNozzle(const VolumeNozzle& nozzle, double step_volume);
// The step volume nearest `wanted` (> 0) for which V_dead / dv is a whole number n >= 1
// (dv = V_dead / n); `wanted` itself when V_dead = 0.
double StepVolume(const VolumeNozzle& nozzle, double wanted);
// The number of steps of `step_volume` that `total_volume` (mm^3) makes, at least 1. Throws Error
// when it is more than kMaxVolumeSteps (or the volumes are not finite), naming `what` is cut
// (e.g. "the plate") and the step, and ending with `fix` (what the user can change).
std::int64_t CheckedStepCount(double total_volume, double step_volume, const std::string& what,
                              const std::string& fix);
// The volume of one image pixel: pitch x line_width x layer_height (mm, mm^3 out).
double PixelStepVolume(double pitch, double line_width, double layer_height);
// The image pipeline's nozzle for pixels of that volume (StepNozzle at PixelStepVolume).
NozzleParams PixelNozzle(const VolumeNozzle& nozzle, double pitch, double line_width,
                         double layer_height);
// The volumes that give per-step xi and n at steps of `step_volume`: the inverse of StepNozzle.
VolumeNozzle FromStepNozzle(const NozzleParams& params, double step_volume);

}  // namespace fusedep
