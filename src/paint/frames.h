// The object's frame: which extrusion is the object's own, and for a plate of several objects
// which object each move belongs to. Colour sources are placed on a frame (color_source.h):
// projections, gradients and meshes use its box, never the plate's.
//
// A move is the object's own extrusion (IsObjectExtrusion) when it deposits material, X and Y are
// known at both its ends (ToolpathMove::xy_known: not a prime at the home position before any
// move set them), it comes after the first layer marker (not start code), and its feature is one
// of the object's: walls, skins, solid and sparse infill, bridges, gap fill. Never: unmarked
// extrusion (kUnknown: Cura's stock prime "G1 F200 E3" at home, a purge line without a marker),
// custom code (PrusaSlicer's start code with its intro line), skirt and brim, support material and
// its interface (a raft is support), wipe tower. Those are hidden extrusion the planners may use
// as buffer (visibility.h); they only have no say in where the object is.
//
// Frames. A file that labels objects (slicer_markers.h) has one frame per labelled object with
// extrusion of its own, in order of first appearance; a move outside every label belongs to the
// object printed last before it (the first object, before any). A file without labels is one
// frame named "". When no move passes the rule (a file without feature markers), the frame falls
// back to every extruding move with known XY (or, failing that, every extruding move) and says so
// in `warnings`.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "paint/color_source.h"
#include "paint/toolpath.h"

namespace fusedep {

bool IsObjectExtrusion(const ToolpathMove& m);

struct ObjectFrame {
  std::string name;  // the object's label ("" in a file without labels)
  Box box;           // of its own extrusion's centre lines; box.floor: its first layer's underside
  std::int64_t moves = 0;  // its own extruding moves
};

struct ObjectFrames {
  std::vector<ObjectFrame> frames;    // at least one
  std::vector<std::int16_t> of_move;  // per move of the toolpath: its frame
  std::vector<std::string> warnings;  // how the frames were found, when not by the rule
  Box Plate() const;                  // the union of the frames' boxes
};

// Throws Error when no move deposits material.
ObjectFrames FindObjectFrames(const Toolpath& path);

// Whether `name` (from --color NAME=SOURCE) names the frame: its label exactly, the label without
// PrusaSlicer's " id:N copy M", the file name of a label that is a path (Cura's), or that name
// without its extension ("box" for "box.stl").
bool FrameNamed(const ObjectFrame& frame, const std::string& name);

// The colour source spec of every frame from --color entries: "NAME=SOURCE" for the frames NAME
// names, one plain "SOURCE" for the others. Throws Error for two plain entries, a NAME no frame
// has (listing the frames), an entry without a source, or a frame left without one.
std::vector<std::string> FrameColorSpecs(const ObjectFrames& frames,
                                         const std::vector<std::string>& entries);

}  // namespace fusedep
