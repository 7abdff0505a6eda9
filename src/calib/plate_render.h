// The scan a nozzle would give of the test plate: the whole plate simulated in print order with
// the nozzle in physical units (eq. 2 at steps of equal volume, paint/nozzle_units.h), each bead
// coloured by Kubelka-Munk of its deposited mixture, drawn as a flat-bed scan seen from above.
//
// Image. Pixel (col, row) has its centre at bed x = x_min + (col + 0.5) / px_per_mm, y = y_max -
// (row + 0.5) / px_per_mm (ScanGeometry): the plate is not mirrored and the bed's back is at the
// top. The background is a grey scanner lid; beads are rectangles bead_width wide along their
// path (the later layer on top), drawn at twice the resolution and averaged down in linear light.
#pragma once
#include "calib/nozzle_plate.h"
#include "color/materials.h"
#include "image/image.h"
#include "paint/nozzle_units.h"

namespace fusedep {

inline constexpr double kMinScanDpi = 20, kMaxScanDpi = 600;
// The largest rendered scan (it is drawn at twice the resolution in floats: 16 Mpx take 768 MB).
inline constexpr std::int64_t kMaxScanPixels = std::int64_t{16} << 20;

struct ScanGeometry {
  double x_min = 0, y_max = 0, px_per_mm = 0;
  int width = 0, height = 0;
};
// The rendered scan's geometry at `dpi`: the plate's strokes and a margin of 5 mm around them.
ScanGeometry RenderedScanGeometry(const PlateLayout& layout, double dpi);

// The deposited mixture of every step of the plate (T x materials, in print order) and the
// step length in mm: the simulator's view of the print, at about `wanted_step` mm a step.
struct PlateDeposit {
  double step = 0;  // mm of bead per step
  Mixtures chamber;
};
PlateDeposit SimulatePlate(const PlateLayout& layout, const VolumeNozzle& nozzle,
                           double wanted_step);

// The rendered scan (materials must name the layout's materials). Throws Error for a dpi outside
// [kMinScanDpi, kMaxScanDpi] or an image of more than kMaxScanPixels.
Image RenderPlateScan(const PlateLayout& layout, const Materials& materials,
                      const VolumeNozzle& nozzle, double dpi);

}  // namespace fusedep
