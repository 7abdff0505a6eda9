// The swatch chart of a colour calibration: which mixtures to print, where each square lies, its
// G-code in the printer's mix dialect, the layout file and a numbered preview.
//
// Mixtures (ChartMixtures): each material alone, every pair at k/L for k = 1 .. L-1 (L the
// mixing levels per pair), and (unless turned off) every triple in equal thirds. The fit
// (calib/color_fit.h) has ColorFitParameters(n) = 6 n - 3 parameters; the chart is determined
// for it when each training set of the default cross-validation (kDefaultColorFolds folds) holds
// at least that many swatches. Levels 0 means automatic (AutoLevels): the coarsest of quarters,
// fifths, eighths, tenths, sixteenths and twentieths (all exact decimals) that is determined:
// 2 materials get sixteenths (17 swatches for 9 parameters), 3 eighths (25 for 15), 4 fifths
// (32 for 21), 5 to 8 quarters (5 materials: 5 + 30 + 10 = 45 swatches for 27).
//
// Layout. Squares of side `size` (rounded to whole bead widths), `gap` apart, in a grid of
// `columns` columns (0: the smallest count that makes the grid at least as wide as tall).
// Seen from above, swatch 1 is at the back left and numbers run left to right, then towards the
// front, like the lines of a page; the chart's front-left corner is the printer's origin (x, y).
//
// G-code. One swatch at a time, all its layers (so the lower layers flush the nozzle of the
// previous mix and the top is the swatch's own): the mix set once (every G1 carries it in
// Marlin's "g1" mode), then `layers` layers of a serpentine fill at one bead width pitch, lines
// along X on even layers and along Y on odd ones, the top layer along X. Layer k (from 0) is
// printed at Z = origin z + k * layer height. Between swatches the nozzle rises travel_lift above
// the chart's top. Relative extrusion, E = line width * layer height / filament area per mm.
// The chart section starts at the line "; --- image: swatch chart ---" and ends at
// "; --- end_gcode ---", between the printer's start and end code.
#pragma once
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "color/materials.h"
#include "image/image.h"
#include "print/printer.h"

namespace fusedep {

// The bounds of the options (CheckSwatchChartOptions; the command line checks the same).
inline constexpr double kMinSwatchSize = 2, kMaxSwatchSize = 200;  // mm
inline constexpr double kMaxSwatchGap = 100;                       // mm
inline constexpr int kSwatchTopLayers = 2;  // seen by the colorimeter; those below flush the nozzle
inline constexpr int kMaxSwatchLayers = 100;
inline constexpr int kMaxSwatchColumns = 1000;

struct SwatchChartOptions {
  double size = 20.0;  // mm: side of a square (a colorimeter's aperture is 4-15 mm across)
  double gap = 5.0;    // mm between squares
  int layers = 8;      // layers per swatch: 1.6 mm at 0.2 mm, opaque for PLA
  int columns = 0;     // 0: automatic
  bool triples = true;
  int levels = 0;  // mixing levels per pair (pairs at k / levels); 0: automatic (AutoLevels)
  // The nozzle's volumes (paint/nozzle_units.h), to check that the layers below the top two
  // flush it: dead + ln(1000) mixing volume (99.9 % of the way to the new mix). <= 0: unchecked.
  double mixing_volume = 0, dead_volume = 0;
};

// Throws Error naming the option that is out of range.
void CheckSwatchChartOptions(const SwatchChartOptions& options);

// The chart's mixtures for `n` materials (2 <= n <= kMaxMaterials) with pairs at k / levels
// (levels in [2, kMaxChartLevels]), as stated above.
inline constexpr int kMaxChartLevels = 100;
std::vector<std::vector<double>> ChartMixtures(int n, bool triples, int levels = 4);
// How many swatches that chart has: n + C(n, 2) (levels - 1) [+ C(n, 3)].
int ChartSwatchCount(int n, bool triples, int levels);
// Whether `count` swatches determine the fit of `n` materials under `folds`-fold
// cross-validation: every training set (count less the largest fold, ceil(count / folds))
// holds at least ColorFitParameters(n) swatches.
bool ChartDetermined(int count, int n, int folds);
// The automatic levels stated above (the finest of the list when none is determined).
int AutoLevels(int n, bool triples);

struct ChartSwatch {
  int number = 0;                 // from 1
  std::vector<double> fractions;  // one per material
  double x = 0, y = 0;            // mm: the square's front-left corner on the bed
  double size = 0;                // mm
  int row = 0, column = 0;        // in the grid, row 0 at the back
};

struct SwatchChart {
  std::vector<std::string> materials;
  std::vector<ChartSwatch> swatches;
  int columns = 0, rows = 0;
  double width = 0, depth = 0;  // mm: of the whole chart
  double size = 0, gap = 0;     // mm
  int layers = 0;
  int levels = 0;  // mixing levels per pair
  double layer_height = 0, line_width = 0;
  double flush_volume = 0;  // mm^3 needed (0: unchecked); below_top_volume: what it gets
  double below_top_volume = 0;
};

// Lays the chart out for these materials on this printer. Throws Error when it does not fit the
// bed, or when the nozzle's volumes are given and the lower layers do not flush it.
SwatchChart LayOutSwatchChart(const Materials& materials, const PrinterDescription& printer,
                              const SwatchChartOptions& options);

// The chart's G-code (see above) in `flavor`.
std::string SwatchChartGcode(const SwatchChart& chart, const PrinterDescription& printer,
                             GcodeFlavor flavor);

// layout.json: the materials, the grid, and per swatch its number, corner and centre (mm), size
// and fractions.
nlohmann::json SwatchLayoutJson(const SwatchChart& chart);

// The chart seen from above at `px_per_mm`, each square in the colour `materials` predict for
// its mixture, with its number; the back of the bed at the top.
Image SwatchChartPreview(const SwatchChart& chart, const Materials& materials, int px_per_mm = 4);

}  // namespace fusedep
