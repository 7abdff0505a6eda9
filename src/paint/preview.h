// The preview of a painted object: a depth-buffered orthographic render of the toolpath's beads,
// coloured per step (the target, and the simulated deposit), from two directions.
//
// Every move of the objects' own extrusion (frames.h: not start code, primes, skirt, supports or
// wipe tower) is sampled every half pixel along its length; each sample takes the colour of the
// step its volume falls in and is splatted as a square of the bead's width (the ;WIDTH: marker,
// else 0.45 mm) into a z-buffer, nearest wins. The picture is a grid: one row per view (the colour
// source's direction, then an oblique view from the front-left and above), one column per colouring
// (target left, deposit right), each panel `panel` pixels square over a white background. With
// `frames`, each frame's box is drawn over the beads in grey, so that the frame each colour source
// was placed on shows.
//
// Bounded work. The camera frames the object's box, at least as wide as its widest bead (a blob
// extruded on one spot, or a 1 um line, is not magnified without end), splats are clipped to the
// panel, and a view draws at most kMaxPreviewWrites pixels: when the half-pixel samples of every
// bead, each its full splat, would write more (a file of very thin layers, hundreds of thousands
// of them, or beads as wide as the object), the samples are thinned evenly along the toolpath to
// fit, so the picture is coarser but the time bounded. Below the budget the samples are exactly
// those above.
#pragma once
#include <array>
#include <string>
#include <vector>

#include "image/image.h"
#include "paint/frames.h"
#include "paint/resample.h"
#include "paint/toolpath.h"

namespace fusedep {

inline constexpr int kMinPreviewPanel = 32, kMaxPreviewPanel = 2048;  // px a side
inline constexpr double kMaxPreviewWrites = 1 << 27;  // pixels written per view (~0.3 s)

// `colors` holds, per colouring, T x 3 sRGB values in [0, 1] (one row per step). Throws Error for
// a panel outside [kMinPreviewPanel, kMaxPreviewPanel].
Image RenderPreview(const Toolpath& path, const PaintSteps& steps,
                    const std::vector<std::array<double, 3>>& views,
                    const std::vector<const std::vector<float>*>& colors, int panel,
                    const ObjectFrames* frames = nullptr);

// The picture with a white strip on top holding each column's label, in black at the left of its
// column (eval's figure font, at twice its size where that fits the panel).
Image WithColumnLabels(const Image& image, int panel, const std::vector<std::string>& labels);

}  // namespace fusedep
