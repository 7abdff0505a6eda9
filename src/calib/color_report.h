// Pictures of a colour fit: the cumulative distribution of cross-validated CIEDE2000 (start
// against fitted, SVG) and the swatches as measured and as each model predicts them (PNG).
#pragma once
#include <string>
#include <vector>

#include "calib/color_fit.h"
#include "image/image.h"

namespace fusedep {

// An SVG line chart: the fraction of swatches (y) whose held-out CIEDE2000 is at most x, for the
// start and for the fit, with each median marked.
std::string CrossValidationSvg(const CrossValidation& cv);

// One tile per swatch, in three vertical bands: measured (left), fitted prediction (middle),
// start prediction (right), numbered by row; `tile` pixels a side, `columns` tiles a row.
Image SwatchComparisonImage(const std::vector<Swatch>& swatches, const Materials& start,
                            const Materials& fitted, int tile = 48, int columns = 10);

}  // namespace fusedep
