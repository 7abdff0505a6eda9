// The rendered scan of the nozzle test plate (see plate_render.h).
#include "calib/plate_render.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "color/kubelka_munk.h"
#include "print/nozzle.h"
#include "util/error.h"

namespace fusedep {

namespace {

constexpr double kMarginMm = 5;
constexpr double kLidReflectance = 0.18;  // a mid-grey scanner lid (linear)
constexpr int kSupersample = 2;

// Walks every stroke in print order in pieces that never cross a step boundary, calling
// visit(stroke, from, to, step) with the piece's end points and the step it belongs to. The step
// index is counted, not recomputed from the running length: at a running length of metres a
// boundary recomputed by floor() can fall a rounding error behind the walk, which then produced
// pieces of negative length and never ended. Each pass of the inner loop either ends the segment
// or moves to the next step, so the walk ends after at most segments + steps pieces.
template <class Visit>
void WalkSteps(const PlateLayout& layout, double step, Visit visit) {
  double x = 0;        // mm of bead extruded before the current point
  std::int64_t k = 0;  // the step the current point lies in
  for (const PlateStroke& s : layout.strokes)
    for (std::size_t i = 1; i < s.path.size(); ++i) {
      const PlatePoint a = s.path[i - 1], b = s.path[i];
      const double d = std::hypot(b.x - a.x, b.y - a.y);
      if (!(d > 0)) continue;
      double done = 0;
      while (done < d) {
        const double to_boundary = static_cast<double>(k + 1) * step - x;
        const bool ends_step = to_boundary <= d - done;
        const double piece = ends_step ? std::max(to_boundary, 0.0) : d - done;
        if (piece > 0) {
          const double f0 = done / d, f1 = std::min(1.0, (done + piece) / d);
          visit(s, PlatePoint{a.x + f0 * (b.x - a.x), a.y + f0 * (b.y - a.y)},
                PlatePoint{a.x + f1 * (b.x - a.x), a.y + f1 * (b.y - a.y)}, k);
        }
        done += piece;
        if (ends_step) {
          ++k;
          x = static_cast<double>(k) * step;
        } else {
          x += piece;
        }
      }
    }
}

// The material commanded at path position s of a stroke.
int MaterialAt(const PlateStroke& s, double at) {
  int m = s.mixes.front().material;
  for (const PlateMix& mix : s.mixes)
    if (mix.at <= at) m = mix.material;
  return m;
}

}  // namespace

ScanGeometry RenderedScanGeometry(const PlateLayout& layout, double dpi) {
  if (!std::isfinite(dpi) || dpi < kMinScanDpi || dpi > kMaxScanDpi)
    throw Error(fmt::format("dpi {} is outside [{}, {}]", dpi, kMinScanDpi, kMaxScanDpi));
  double lo_x = 1e300, lo_y = 1e300, hi_x = -1e300, hi_y = -1e300;
  for (const PlateStroke& s : layout.strokes)
    for (const PlatePoint& q : s.path) {
      lo_x = std::min(lo_x, q.x), hi_x = std::max(hi_x, q.x);
      lo_y = std::min(lo_y, q.y), hi_y = std::max(hi_y, q.y);
    }
  ScanGeometry g;
  g.px_per_mm = dpi / 25.4;
  g.x_min = lo_x - kMarginMm;
  g.y_max = hi_y + kMarginMm;
  const double w = (hi_x - lo_x + 2 * kMarginMm) * g.px_per_mm;
  const double h = (hi_y - lo_y + 2 * kMarginMm) * g.px_per_mm;
  CheckImageSize(static_cast<std::int64_t>(std::ceil(w)), static_cast<std::int64_t>(std::ceil(h)),
                 "rendered scan");
  if (std::ceil(w) * std::ceil(h) > static_cast<double>(kMaxScanPixels))
    throw Error(
        fmt::format("a rendered scan of {:.0f} x {:.0f} px is more than {} Mpx: use a lower "
                    "--dpi",
                    std::ceil(w), std::ceil(h), kMaxScanPixels >> 20));
  g.width = static_cast<int>(std::ceil(w));
  g.height = static_cast<int>(std::ceil(h));
  return g;
}

PlateDeposit SimulatePlate(const PlateLayout& layout, const VolumeNozzle& nozzle,
                           double wanted_step) {
  const double area = layout.BeadArea();
  double total = 0;
  for (const PlateStroke& s : layout.strokes) total += s.Length();
  // Steps of about `wanted_step` mm, coarser on a long plate; StepVolume then rounds the volume
  // to a whole fraction of the dead volume, which makes it at most twice finer unless the dead
  // volume is under half the step (then the step is the dead volume itself), so the count is
  // checked after that conversion.
  const double coarsest = 2 * total / static_cast<double>(kMaxVolumeSteps);
  const double dv = StepVolume(nozzle, std::max(wanted_step, coarsest) * area);
  const std::int64_t count = CheckedStepCount(
      total * area, dv, "the plate's simulation",
      fmt::format("the nozzle's dead volume of {:.3g} mm^3 sets the step: a nozzle file with a "
                  "dead volume of 0 or of at least {:.3g} mm^3 renders this plate",
                  nozzle.dead_volume, total * area / static_cast<double>(kMaxVolumeSteps)));
  PlateDeposit d;
  d.step = dv / area;
  const int n = static_cast<int>(layout.materials.size());
  // The command of a step is the material at the middle of its first piece.
  std::vector<int> command;
  command.reserve(static_cast<std::size_t>(count) + 1);
  const PlateStroke* stroke = nullptr;
  double stroke_x = 0, x = 0;
  WalkSteps(layout, d.step, [&](const PlateStroke& s, PlatePoint a, PlatePoint b, std::int64_t k) {
    if (&s != stroke) {
      stroke = &s;
      stroke_x = x;
    }
    const double len = std::hypot(b.x - a.x, b.y - a.y);
    while (static_cast<std::int64_t>(command.size()) <= k)
      command.push_back(MaterialAt(s, x - stroke_x + len / 2));
    x += len;
  });
  const auto steps = static_cast<std::int64_t>(command.size());
  Mixtures u(static_cast<std::size_t>(steps), n);
  for (std::int64_t t = 0; t < steps; ++t)
    u.row(static_cast<std::size_t>(
        t))[static_cast<std::size_t>(command[static_cast<std::size_t>(t)])] = 1;
  NozzleParams params = StepNozzle(nozzle, dv);
  if (static_cast<int>(params.default_mixture.size()) != n) params.default_mixture.clear();
  d.chamber = NozzleForward(params, u);
  return d;
}

Image RenderPlateScan(const PlateLayout& layout, const Materials& materials,
                      const VolumeNozzle& nozzle, double dpi) {
  const ScanGeometry g = RenderedScanGeometry(layout, dpi);
  MatchPlateMaterials(layout, materials);
  const KubelkaMunk km(SubsetMaterials(materials, layout.materials));
  const double scale = g.px_per_mm * kSupersample;
  const PlateDeposit deposit = SimulatePlate(layout, nozzle, std::min(0.25, 0.5 / scale));
  cv::Mat canvas(g.height * kSupersample, g.width * kSupersample, CV_32FC3,
                 cv::Scalar::all(kLidReflectance));
  constexpr int kShift = 4;  // fractional bits of the polygon corners
  auto px = [&](double x, double y) {
    return cv::Point(static_cast<int>(std::lround((x - g.x_min) * scale * (1 << kShift))),
                     static_cast<int>(std::lround((g.y_max - y) * scale * (1 << kShift))));
  };
  const double half = layout.bead_width / 2;
  WalkSteps(
      layout, deposit.step, [&](const PlateStroke&, PlatePoint a, PlatePoint b, std::int64_t k) {
        const double len = std::hypot(b.x - a.x, b.y - a.y);
        if (len <= 0) return;
        const double nx = -(b.y - a.y) / len * half, ny = (b.x - a.x) / len * half;
        const cv::Point quad[4] = {px(a.x + nx, a.y + ny), px(b.x + nx, b.y + ny),
                                   px(b.x - nx, b.y - ny), px(a.x - nx, a.y - ny)};
        const auto r = km.Reflectance(deposit.chamber.row(static_cast<std::size_t>(k)).data());
        cv::fillConvexPoly(canvas, quad, 4, cv::Scalar(r[0], r[1], r[2]), cv::LINE_8, kShift);
      });
  cv::Mat small;
  cv::resize(canvas, small, cv::Size(g.width, g.height), 0, 0, cv::INTER_AREA);
  Image out;
  out.width = g.width;
  out.height = g.height;
  out.rgb.resize(out.Pixels() * 3);
  for (int y = 0; y < g.height; ++y)
    for (int xx = 0; xx < g.width; ++xx) {
      const cv::Vec3f v = small.at<cv::Vec3f>(y, xx);
      for (int c = 0; c < 3; ++c) {
        const double e = color::LinearToSrgb(std::clamp(static_cast<double>(v[c]), 0.0, 1.0));
        out.rgb[(static_cast<std::size_t>(y) * g.width + xx) * 3 + c] =
            static_cast<std::uint8_t>(std::lround(e * 255));
      }
    }
  return out;
}

}  // namespace fusedep
