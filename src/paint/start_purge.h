// The planned start of a painted print: what the chamber holds before the first visible colour,
// and a purge line added to the slicer's file where the hidden lead-in is too short for the
// nozzle's lag.
//
// The chamber starts at the nozzle's default mixture (nozzle_units.h). Everything deposited
// before the first move whose feature is seen (visibility weight > 0: a skirt, a brim, a purge
// line of the start code, inner walls) is hidden buffer, free for the planner to change the mix
// in (paint.h plans it with weight 0). The planner cannot bring the chamber from the default
// mixture to the first visible colour in less than
//
//     V_need = V_dead + ln(1 / residual) * V_mix        (residual: kStartPurgeResidual)
//
// mm^3 of melt (the plug-flow delay, then the stirred chamber's exponential; the same rule as the
// swatch chart's flush, calib/swatch_chart.h). When the hidden lead-in holds less, a purge line of
// the missing volume is laid before the first depositing move:
//
//   where:  on the first layer's height, in front of (smaller y than) everything the first layer
//           deposits (skirt and brim included), kPurgeGap mm from it: rows along X spanning the
//           first layer's extent in X (at least kMinPurgeRow mm, centred on it), one bead width
//           apart, a serpentine towards the front; behind the object (larger y) when the bed's
//           front edge (y = kPurgeMargin) leaves no room, and an Error naming --no-start-purge
//           when neither side fits the bed;
//   bead:   the first depositing move's width and height markers (else the printer's line width
//           and layer height), E = length * width * height / filament area;
//   text:   "; fusedep start purge: ..." and ";TYPE:Skirt/Brim" (so it is hidden and outside the
//           object's box), a lifted travel, the rows at the first depositing move's feed rate,
//           a lifted travel back to where that move starts, its feed rate again, the feature
//           marker that was in force, and "; fusedep start purge end". Relative E (M83) prints
//           each row's E; absolute E (M82) sets G92 E0 first and restores the E position after.
#pragma once
#include <array>
#include <optional>
#include <string>

#include "paint/nozzle_units.h"
#include "paint/toolpath.h"
#include "paint/visibility.h"

namespace fusedep {

// The fraction of the change from the default mixture to the first visible colour that may be
// left when the first visible step is laid (the chamber's exponential after the dead volume):
// 1e-5, so V_need = V_dead + 11.5 V_mix. Small because a trace of a strong tinter shows: on the
// demo vase (docs/paint.md) 1e-4 leaves its first layer at mean CIEDE76 0.016 against 0.0017 on
// the layers above, 1e-5 at 0.0016.
inline constexpr double kStartPurgeResidual = 1e-5;
inline constexpr double kPurgeGap = 3.0;      // mm between the first layer and the purge
inline constexpr double kPurgeMargin = 2.0;   // mm kept from the bed's edges
inline constexpr double kMinPurgeRow = 30.0;  // mm: shortest row of the purge line

struct StartPurgeOptions {
  bool enabled = true;
  double line_width = 0.45, layer_height = 0.2;   // mm: the bead when the G-code has no markers
  double filament_diameter = 1.75;                // mm
  double travel_feed = 6000;                      // mm/min
  double lift = 1.0;                              // mm above the first layer while travelling
  std::optional<std::array<double, 2>> bed_size;  // mm; absent: only y >= kPurgeMargin is checked
};

struct StartPurge {
  double hidden_volume = 0;  // mm^3 deposited before the first visible move
  double needed_volume = 0;  // V_need above
  double added_volume = 0;   // mm^3 of the purge line (0: none added)
  int rows = 0;
  double x0 = 0, x1 = 0, y0 = 0, y1 = 0;  // mm: the rows' extent (centre lines)
  std::int64_t before_line = -1;          // the line the purge goes before (-1: none)
  std::string text;                       // the lines to insert, each ending in '\n'
};

// Measures the hidden lead-in and plans the purge (none when disabled, when the lead-in is long
// enough, or when nothing is seen). Throws Error when the purge fits neither side of the bed.
StartPurge PlanStartPurge(const Toolpath& path, const Visibility& visibility,
                          const VolumeNozzle& nozzle, const StartPurgeOptions& options);

// The G-code text with the purge inserted before its line (the text unchanged when none).
std::string WithStartPurge(const Toolpath& path, const StartPurge& purge);

}  // namespace fusedep
