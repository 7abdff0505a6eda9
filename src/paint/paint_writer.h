// The painted G-code: the slicer's file with mix commands inserted and its extruding moves split
// where the planned mix changes.
//
// Rules (docs/paint.md):
// - Every line that is not an extruding move is copied unchanged (comments, M-codes, travel,
//   retractions, unretractions, G92, the start and end code).
// - Mixes. The planned commands (one row per step of resample.h) are cut into runs of steps in
//   which every mix fraction spans at most `merge_tolerance` (max - min per material, as print's
//   writer merges); a run carries the mean mix of its steps, rounded to `decimals` decimals that
//   sum to exactly 1 (print/mix_command.h), and neighbouring runs with the same rounded mix are
//   one. A mix command (the dialect's M165, M163+M164 or M567 line, or in Marlin "g1" mode the
//   factors on the move) is written where the rounded mix changes, and only there.
// - Splits. An extruding move whose volume spans a run boundary is cut there: each piece is a
//   G1 to the point on the original segment where that volume is reached (X Y, and Z when the
//   move changes Z, at 3 decimals: within 0.5 um of the segment), the first piece repeats the
//   move's F if it had one, and the last piece is the original line itself (its comment kept),
//   ending at the original coordinates. A piece that would print no E is not written.
// - E. Pieces print E with D = max(the move's E decimals, 5) decimals. Relative E (M83): each
//   piece's E is the difference of the rounded running share of the move's E, so the pieces add
//   up to exactly the printed original. Absolute E (M82): each piece ends at the rounded
//   intermediate E and the last keeps the original's word, so the total is the original's.
//   Either way no rounding is carried from one move to the next: no drift over a file.
// - The header lines are inserted before the first line that holds a command.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "color/mixture.h"
#include "paint/toolpath.h"
#include "print/mix_command.h"

namespace fusedep {

struct PaintWriterOptions {
  MixDialect dialect;
  double merge_tolerance = 0.01;
  std::vector<std::string> material_names;
  std::string header;  // comment lines, each ending in '\n'
};

struct PaintWriteStats {
  std::int64_t moves_split = 0;     // original moves cut into pieces
  std::int64_t moves_added = 0;     // pieces written beyond the original moves
  std::int64_t mix_changes = 0;     // mix commands written
  std::vector<double> filament_mm;  // per material, mm of filament deposited
};

// The mix the writer sets for each step: its run's rounded mean (the rules above), as fractions;
// steps x materials. What a printer is fed where the plan asked for `commands`.
Mixtures WrittenMixes(const Mixtures& commands, double merge_tolerance, int decimals);

// Writes the painted G-code. `cumulative` and `step_volume` are those of the resampled steps and
// `commands` has one row per step. Throws Error (before producing any text) when the commands are
// not steps x materials, hold a non-finite or negative value or a row off the simplex, the names
// are empty or more than Marlin's channels, or the options are out of range.
std::string WritePaintedGcode(const Toolpath& path, const std::vector<double>& cumulative,
                              double step_volume, const Mixtures& commands,
                              const PaintWriterOptions& options, PaintWriteStats* stats = nullptr,
                              const FractionFn& progress = {});

}  // namespace fusedep
