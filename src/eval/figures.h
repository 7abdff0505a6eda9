// Evaluation figures as images: comparison strips with a zoomed inset of one region in every
// panel (the paper's figures 2 and 4), and per-pixel colour-error maps with a legend bar.
//
// Layout of a comparison strip (ComparisonStrip): one column per panel, left to right, `gap`
// pixels apart on a white background. A column is, top to bottom: its label (drawn with
// stb_easy_font, black), the full panel with the region outlined, and the inset: the region
// enlarged `zoom` times by nearest neighbour (every source pixel becomes a zoom x zoom block)
// and framed. All panels must have the same size.
//
// Layout of an error strip (ErrorStrip): the same columns holding error maps, all on one colour
// scale from 0 to `max`, and at the right a vertical legend bar (max at the top, 0 at the
// bottom) with its tick values written beside it.
#pragma once
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "image/image.h"

namespace fusedep {

// A square window of an image, in pixels.
struct Region {
  int x = 0, y = 0;  // top-left corner
  int size = 0;
};

// The size x size window of `image` with the largest gradient energy: the sum, over the window,
// of the squared differences between horizontally and between vertically adjacent pixels (all
// three channels, 8-bit units; a pair counts when both pixels are inside the window). `size` is
// clamped to the image's smaller side. Ties go to the first window in raster order (top-most,
// then left-most). Throws Error for an empty image or size < 1.
Region HighFrequencyRegion(const Image& image, int size);

// The inset zoom that fits a region into a panel of `width` pixels: the largest integer k with
// k * region_size <= width, at least 1.
int InsetZoom(int width, int region_size);

struct Panel {
  std::string label;  // printable ASCII; others are drawn as '?'
  Image image;
};

struct StripOptions {
  int gap = 8;   // pixels between columns and around the strip
  int zoom = 0;  // inset enlargement; 0: InsetZoom(panel width, region size)
  // Label scale (integer pixel size of the font); 0: 2 for panels >= 160 px wide, else 1.
  int text_scale = 0;
};

// Geometry of a strip, for tests and for anyone placing things on it.
struct StripLayout {
  int width = 0, height = 0;  // of the whole strip
  int label_height = 0;       // band above each panel
  int zoom = 0;
  int column_width = 0;  // max(panel width, inset side)
  int panel_top = 0;     // y of each full panel's top row
  int inset_top = 0;     // y of each inset's top row
  int inset_side = 0;    // zoom * region.size
  int gap = 0;
  // x of column i's left edge; a panel (or inset) narrower than the column is centred in it.
  int ColumnLeft(int i) const { return gap + i * (column_width + gap); }
};
StripLayout ComparisonStripLayout(int panels, int panel_width, int panel_height,
                                  const Region& region, const StripOptions& options = {});

// The comparison strip described above. Throws Error if there are no panels, the panels differ
// in size, or the region does not lie inside them.
Image ComparisonStrip(const std::vector<Panel>& panels, const Region& region,
                      const StripOptions& options = {});

// The error colour scale at t in [0, 1] (clamped; NaN as 0): dark blue through purple and
// orange to pale yellow, lightness increasing throughout, so a grey-scale copy keeps the order.
std::array<std::uint8_t, 3> ErrorColor(double t);

// An error map: pixel i coloured ErrorColor(values[i] / max). Throws Error unless values holds
// width * height entries and max > 0.
Image ErrorMap(std::span<const float> values, int width, int height, double max);

// A scale maximum for error maps: the q-quantile (0 < q <= 1) of the finite values, rounded up
// to 1, 2 or 5 times a power of ten; 1 when there are no positive values.
double ErrorScaleMax(std::span<const float> values, double q = 0.99);

struct ErrorPanel {
  std::string label;
  std::vector<float> values;  // width x height, row-major
};

// The error strip described above. Throws Error if there are no panels, a panel's values do not
// hold width * height entries, or max <= 0.
Image ErrorStrip(const std::vector<ErrorPanel>& panels, int width, int height, double max,
                 const StripOptions& options = {});

// Draws `text` with its top-left corner at (x, y), `scale` image pixels per font pixel, clipped
// to the image. Returns the width drawn, in pixels.
int DrawText(Image& image, int x, int y, const std::string& text, int scale,
             std::array<std::uint8_t, 3> color);
// Size of `text` as DrawText would draw it.
int TextWidth(const std::string& text, int scale);
int TextHeight(int scale);

}  // namespace fusedep
