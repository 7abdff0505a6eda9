// How much of each feature's extrusion is seen on the finished object: the per-step weight of its
// colour error when planning and scoring a painted print.
//
// Defaults (DESIGN.md, "Painting a sliced object"): the outer surface counts fully, what the
// outer surface covers not at all:
//   1: external_perimeter, overhang_perimeter, top_solid, bottom_solid
//   0: perimeter (inner walls), solid_infill, infill, bridge, gap_fill, skirt, support,
//      support_interface, wipe_tower, custom, unknown
// A user overrides any of them with "name=weight" (weight in [0, 1000]; names as FeatureName).
#pragma once
#include <array>
#include <string>
#include <vector>

#include "paint/toolpath.h"

namespace fusedep {

struct Visibility {
  std::array<double, static_cast<std::size_t>(Feature::kCount)> weight{};
  double operator[](Feature f) const { return weight[static_cast<std::size_t>(f)]; }
};

Visibility DefaultVisibility();
// The defaults with each "name=weight" applied in order. Throws Error naming a bad entry (an
// unknown name, listing the valid ones, or a weight that is not a number in [0, 1000]).
Visibility ParseVisibility(const std::vector<std::string>& overrides);

}  // namespace fusedep
