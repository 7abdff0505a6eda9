// Shared by the G-code harnesses: a toolpath painted with a mix that changes every step.
#pragma once
#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

#include "paint/paint_writer.h"
#include "paint/resample.h"
#include "paint/toolpath.h"

namespace fusedep::fuzz {

// The painted G-code of `tp` (1.75 mm filament) cut into about `steps` steps of two materials
// that alternate step by step, so that every depositing move is split and rewritten.
inline std::string PaintAlternating(const Toolpath& tp, int steps) {
  const double area = 0.25 * std::numbers::pi * 1.75 * 1.75;
  const auto cumulative = CumulativeVolume(tp, area);
  const double dv = std::max(cumulative.back() / steps, 1e-3);
  const auto count = static_cast<std::size_t>(std::max(1.0, std::ceil(cumulative.back() / dv)));
  Mixtures u(count, 2);
  for (std::size_t t = 0; t < count; ++t) u.row(t)[t % 2] = 1.0;
  PaintWriterOptions o;
  o.material_names = {"a", "b"};
  return WritePaintedGcode(tp, cumulative, dv, u, o);
}

}  // namespace fusedep::fuzz
