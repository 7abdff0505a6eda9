// The toolpath resampled into planning steps of equal extruded volume (nozzle_units.h).
//
// Every move that deposits material (ToolpathMove::deposit > 0) lays deposit x filament area
// mm^3, spread evenly along it; the moves, in file order, make one line of volume v in
// [0, V_total). Step t is the volume [t dv, (t + 1) dv) (the last step may be shorter), and a
// piece is the part of one move inside one step. Travel, retractions and unretractions lay no
// volume and are in no step. Each step gets
//   weight:  the volume-weighted mean of its pieces' visibility weights (visibility.h);
//   colour:  the mean of the colour source at its pieces' midpoints (each piece's: the source of
//            its move's frame, for its move's tool; ColorSource::AtHidden for a piece of weight
//            0), weighted by piece volume x (weight + 1e-3), so a step that is partly seen takes
//            the colour of its seen part;
//   point:   the midpoint of its largest-weight piece (for previews and per-layer plots);
//   layer:   that piece's layer.
// Equal volume is the choice because the chamber mixes by volume: eq. 2 then has one xi and n
// for every step, whatever the bead's width, height or speed.
#pragma once
#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "paint/color_source.h"
#include "paint/frames.h"
#include "paint/toolpath.h"
#include "paint/visibility.h"

namespace fusedep {

// The moves' deposited volumes in file order as a cumulative line: start[k] is the volume before
// move k (every move, travel included, so that start has moves + 1 entries).
std::vector<double> CumulativeVolume(const Toolpath& path, double filament_area);

// Calls fn(step, move, v0, v1) for every piece, in order: move `move` of path.moves deposits
// volume [v0, v1) (absolute volume coordinates) inside step `step`.
void ForEachPiece(const Toolpath& path, const std::vector<double>& cumulative, double step_volume,
                  const std::function<void(std::int64_t, std::size_t, double, double)>& fn);

// The point a move reaches at volume v of [cumulative[k], cumulative[k + 1]].
std::array<double, 3> PointAt(const ToolpathMove& m, double v0, double v1, double v);

struct PaintSteps {
  double step_volume = 0;          // mm^3
  std::int64_t count = 0;          // T
  std::vector<double> cumulative;  // CumulativeVolume
  std::vector<float> weight;       // T
  std::vector<float> linear_rgb;   // T x 3: the target from the colour source
  std::vector<float> point;        // T x 3, mm
  std::vector<int> layer;          // T
  Box box;                         // the plate's box: the union of the frames' (frames.h)
};

// The box of what the objects are made of: the union of their frames (frames.h). Throws Error for
// no deposit.
Box ObjectBox(const Toolpath& path);

// Where each move's colour comes from: the source of its frame (one per frame of `frames`).
struct MoveColors {
  const ObjectFrames* frames = nullptr;
  std::vector<const ColorSource*> sources;  // per frame
};

// Resamples. Throws Error when the toolpath deposits nothing or needs more than kMaxVolumeSteps
// steps (paint/nozzle_units.h; checked after the step's conversions, before anything is
// allocated for the steps).
// `progress` (may be empty) gets the fraction of the moves done.
PaintSteps Resample(const Toolpath& path, double filament_area, double step_volume,
                    const Visibility& visibility, const MoveColors& colors,
                    const FractionFn& progress = {});
// The same with one source for every move.
PaintSteps Resample(const Toolpath& path, double filament_area, double step_volume,
                    const Visibility& visibility, const ColorSource& source,
                    const FractionFn& progress = {});

}  // namespace fusedep
