// The stratified baseline (control/sublayer.h) as a planner: it maps the image into the CMY
// gamut, plans the strata and their thicknesses, and returns them as a StratifiedPlan.
//
// "sublayer" plans the thicknesses under Song et al.'s linear model; "sublayer-superposed" then
// re-plans them under the superposition model the strata are seen with. Both need the image the
// job came from (PlanInput::image: the method plans per pixel of a raster) and materials with
// cyan, magenta and yellow (Prepare loads their gamut table through the pipeline). The job's
// weights, in path order, say which pixels count: the strata enclose their mixtures only.
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include "color/layer_optics.h"
#include "color/superposition.h"
#include "control/controller.h"
#include "control/sublayer.h"
#include "image/image.h"

namespace fusedep {

// How a sublayer print is planned and seen.
struct SublayerSettings {
  bool superposed = false;       // plan the thicknesses under the superposition model
  double layer_height_mm = 0.2;  // the printer's layer height: the strata's total
};

// A colour the CMY gamut map moves by more than this (mean CIEDE76 units) was out of the gamut.
inline constexpr double kOutOfGamutDeltaE = 1.0;

// A stratified plan and what is needed to see it.
struct StratifiedPlan {
  SublayerPlan plan;
  Image cmy_target;               // target-cmy.png: the image mapped into the CMY gamut
  std::vector<float> cmy_lab;     // raster order, pixels x 3: the CMY-mapped colours, CIELAB
  std::int64_t out_of_gamut = 0;  // pixels the CMY gamut map moved by > kOutOfGamutDeltaE
  SublayerSettings settings;
  LayerOptics optics;           // the CMY materials' (scattering per mm, substrate)
  Superposition superposition;  // how the strata are seen: over the CMY materials
  LinearMixing linear;          // the model the method plans with
};

std::unique_ptr<Planner> MakeSublayerPlanner(const ControllerOptions& options);
std::unique_ptr<Planner> MakeSuperposedSublayerPlanner(const ControllerOptions& options);

}  // namespace fusedep
