// The nozzle test plate: where every bead goes, which material it is commanded in, and where the
// registration markers are; its G-code and its layout file.
//
// What is printed, in this order (each a stroke: one continuous extrusion along a polyline, at
// one height, with the commanded material changing at known path positions):
//   1. a purge strip in the lightest material, in front of the plate (the chamber's start),
//   2. the base layer in the lightest material: a serpentine raster of the plate rectangle,
//   3. a purge strip in the darkest material, in front of the first one,
//   4. the ArUco markers on the base, each black cell rastered in the darkest material (bead
//      runs across consecutive black cells of a cell row; the base shows through the others),
//   5. one test line per pair A:B on the base: a serpentine lane of rows joined by short
//      connectors, commanded A for its first `segment` mm (the lead-in: it flushes whatever the
//      chamber held), B for the next `segment` mm, A for the last `segment` mm. The steps A->B
//      and B->A are commanded at path positions `segment` and 2 `segment` (mm of bead from the
//      line's start, connectors included).
// Every bead has the same cross-section: bead_width x layer_height, so a mm of bead is
// bead_width * layer_height mm^3 of melt (as print's G-code: E = length * width * height /
// filament area). The chamber advances by that volume (paint/nozzle_units.h); travel holds it.
//
// Sizes. `segment` = lag_volume / (bead_width * layer_height) + reference mm: the last
// `reference` mm of the lead-in, of the B segment and of the line are pure A, B and A as long as
// dead_volume + 6 mixing_volume <= lag_volume (the exponential is then within e^-6 = 0.25 % of
// its end), and the scan fit takes its colour references there. The plate's coordinates are the
// bed's (mm, y to the back); seen from above, marker corners are listed in ArUco's order (the
// marker image's top-left, top-right, bottom-right, bottom-left; top = larger y).
//
// Layout file (layout.json, written by PlateLayoutToJson, read by PlateLayoutFromJson):
//   format "fusedep-nozzle-plate", version 1, materials [names], materials_file, lightest,
//   darkest, bead_width, layer_height, lag_volume, reference_length, plate {x0, y0, x1, y1},
//   dictionary (an OpenCV ArUco dictionary name), marker_cell, markers [{id, corners [[x, y] x4],
//   cells [[x0, y0, x1, y1] ...] (the black cells)}], lines [{a, b, pair [names], stroke,
//   length, start, end, steps [{at, from, to}], reference {a [[s0, s1] ...], b [[s0, s1]]}}],
//   strokes [{section, z, path [[x, y] ...], mixes [{at, material}]}].
//
// Bounds, the same for the plate made and the layout read, so that every plate written can be
// read back and a layout cannot ask for more work than the largest plate: bead width in
// (0, kMaxPlateBeadWidth] mm, layer height in (0, kMaxPlateLayerHeight] mm, lag volume in
// (0, kMaxNozzleVolume] mm^3, at most kMaxPlateBeadMm mm of bead and kMaxPlatePoints path points
// over all strokes (MakeNozzlePlate checks them from the plate's sizes before laying out a single
// point), positions within kMaxPlateMm. A layout read must also agree with itself: each line has
// its own stroke, of the line's length, with its steps at segment and 2 segment and its end at 3
// segment, segment = lag_volume / (bead_width x layer_height) + reference_length (a layout whose
// bead was edited no longer says where the plate's volumes are, and its fit would be nonsense).
#pragma once
#include <array>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <utility>
#include <vector>

#include "color/materials.h"
#include "paint/nozzle_units.h"
#include "print/mix_command.h"
#include "print/printer.h"

namespace fusedep {

inline constexpr double kMaxPlateBeadWidth = 10;   // mm
inline constexpr double kMaxPlateLayerHeight = 5;  // mm
inline constexpr double kMaxPlateBeadMm = 1.0e5;  // mm of bead over all strokes (the default: 15 m)
inline constexpr std::size_t kMaxPlatePoints = std::size_t{1} << 20;  // path points, all strokes
inline constexpr double kMaxPlateMm = 1.0e5;                          // |x|, |y| of any point
inline constexpr double kMaxPlateReference = 1000;                    // mm of a pure window
inline constexpr double kMaxPlateRow = 1000;                          // mm of a lane row

struct PlatePoint {
  double x = 0, y = 0;  // mm, bed coordinates
};

// A change of the commanded material at path position `at` (mm from the stroke's start).
struct PlateMix {
  double at = 0;
  int material = 0;
};

struct PlateStroke {
  std::string section;  // what it is, written as a G-code section comment
  double z = 0;         // nozzle height, mm
  std::vector<PlatePoint> path;
  std::vector<PlateMix> mixes;  // first at 0, increasing
  double Length() const;
  // The point at path position s (clamped to the path), and the unit direction there.
  PlatePoint At(double s, PlatePoint* direction = nullptr) const;
};

struct PlateMarker {
  int id = 0;
  std::array<PlatePoint, 4> corners;         // ArUco order, seen from above
  std::vector<std::array<double, 4>> cells;  // black cells: x0, y0, x1, y1
};

struct PlateLine {
  int a = 0, b = 0;  // materials (indices into PlateLayout::materials)
  int stroke = 0;    // its stroke
  double length = 0;
  double step_ab = 0, step_ba = 0;  // path positions of the commanded steps
  std::vector<std::pair<double, double>> reference_a, reference_b;  // pure windows [s0, s1]
};

struct PlateLayout {
  std::vector<std::string> materials;
  std::string materials_file;
  int lightest = 0, darkest = 0;
  double bead_width = 0, layer_height = 0;
  double lag_volume = 0, reference_length = 0;
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // the base layer
  std::string dictionary = "DICT_4X4_50";
  double marker_cell = 0;
  std::vector<PlateMarker> markers;
  std::vector<PlateLine> lines;
  std::vector<PlateStroke> strokes;                              // in print order
  double BeadArea() const { return bead_width * layer_height; }  // mm^3 per mm of bead
};

struct PlateOptions {
  std::vector<std::pair<int, int>> pairs;  // empty: consecutive materials (0:1, 1:2, ...)
  double bead_width = 0;                   // mm; 0: twice the printer's line width
  double layer_height = 0;                 // mm; 0: 1.5 times the printer's layer height
  double lag_volume = 0;                   // mm^3; 0: 1.25 (dead + 6 mixing) of `guess`
  VolumeNozzle guess;                      // the nozzle the plate is sized for
  double row_length = 120;                 // mm of each lane row
  double reference_length = 15;            // mm of each pure window
};

// Parses "cyan:white,magenta:yellow" against the material names; Error naming a bad pair.
std::vector<std::pair<int, int>> ParsePairs(const std::string& text, const Materials& materials);

// The plate for these materials on this printer (placed at the centre of its bed when it has a
// bed size, else at its origin). Throws Error for a bad option or a plate off the bed.
PlateLayout MakeNozzlePlate(const PrinterDescription& printer, const Materials& materials,
                            const PlateOptions& options);

// The plate's G-code in `dialect` (header, the printer's start code, the strokes with the mix
// set through print/mix_command.h wherever the commanded material changes, end code).
std::string WritePlateGcode(const PlateLayout& layout, const PrinterDescription& printer,
                            GcodeFlavor flavor);

nlohmann::json PlateLayoutToJson(const PlateLayout& layout);
// Reads a layout back; `source` names it in errors (every field checked).
PlateLayout PlateLayoutFromJson(const nlohmann::json& json, const std::string& source);
PlateLayout LoadPlateLayout(const std::string& path);

// The indices of the layout's materials in `materials` (which must name them all).
std::vector<int> MatchPlateMaterials(const PlateLayout& layout, const Materials& materials);

}  // namespace fusedep
