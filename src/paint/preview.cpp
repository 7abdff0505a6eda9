// Orthographic z-buffered bead render (preview.h).
#include "paint/preview.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "eval/figures.h"
#include "util/error.h"

namespace fusedep {

namespace {

using Vec = std::array<double, 3>;

Vec Cross(const Vec& a, const Vec& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double Dot(const Vec& a, const Vec& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec Unit(Vec v) {
  const double n = std::sqrt(Dot(v, v));
  for (double& x : v) x /= n;
  return v;
}

struct Camera {
  Vec right, up, forward, centre;
  double scale = 1;  // px per mm
  int size = 0;
  // Frames `box` (at least `min_extent` mm from its centre across the view).
  Camera(Vec towards_viewer, const Box& box, int px, double min_extent) : size(px) {
    forward = Unit({-towards_viewer[0], -towards_viewer[1], -towards_viewer[2]});
    const Vec z{0, 0, 1};
    const Vec world_up = std::abs(Dot(forward, z)) > 0.99 ? Vec{0, 1, 0} : z;
    right = Unit(Cross(forward, world_up));
    up = Cross(right, forward);
    for (int i = 0; i < 3; ++i) centre[i] = 0.5 * (box.lo[i] + box.hi[i]);
    double extent = std::max(1e-6, min_extent);
    for (int c = 0; c < 8; ++c) {
      const Vec p{c & 1 ? box.hi[0] : box.lo[0], c & 2 ? box.hi[1] : box.lo[1],
                  c & 4 ? box.hi[2] : box.lo[2]};
      const Vec d{p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]};
      extent = std::max({extent, std::abs(Dot(d, right)), std::abs(Dot(d, up))});
    }
    scale = 0.45 * px / extent;
  }
  // Pixel x, y and depth (smaller is nearer).
  Vec Project(const Vec& p) const {
    const Vec d{p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]};
    return {size * 0.5 + Dot(d, right) * scale, size * 0.5 - Dot(d, up) * scale, Dot(d, forward)};
  }
};

// The 12 edges of a box, drawn in grey into one panel of the image (at column offset x0, row y0).
void DrawBox(Image& img, const Camera& cam, const Box& b, int x0, int y0) {
  auto corner = [&](int c) {
    return cam.Project(
        {c & 1 ? b.hi[0] : b.lo[0], c & 2 ? b.hi[1] : b.lo[1], c & 4 ? b.hi[2] : b.floor});
  };
  for (int c = 0; c < 8; ++c)
    for (int bit : {1, 2, 4}) {
      if (c & bit) continue;
      const Vec p = corner(c), q = corner(c | bit);
      const int n = 2 + static_cast<int>(std::hypot(q[0] - p[0], q[1] - p[1]));
      for (int s = 0; s <= n; ++s) {
        const double f = double(s) / n;
        const int x = static_cast<int>(p[0] + f * (q[0] - p[0]));
        const int y = static_cast<int>(p[1] + f * (q[1] - p[1]));
        if (x < 0 || y < 0 || x >= cam.size || y >= cam.size) continue;
        const std::size_t o =
            (static_cast<std::size_t>(y0 + y) * static_cast<std::size_t>(img.width) + x0 + x) * 3;
        for (int ch = 0; ch < 3; ++ch) img.rgb[o + ch] = 128;
      }
    }
}

constexpr double kDefaultBeadWidth = 0.45;  // mm, when the slice has no width marker

// A move drawn: it deposits, and with `frames` it is the objects' own extrusion (frames.h; every
// depositing move when the frames fell back), else it is not skirt, wipe tower or custom code.
bool Drawn(const ToolpathMove& m, const PaintSteps& steps, std::size_t k,
           const ObjectFrames* frames) {
  if (!(steps.cumulative[k + 1] > steps.cumulative[k])) return false;
  if (frames) return IsObjectExtrusion(m) || !frames->warnings.empty();
  return m.feature != Feature::kSkirt && m.feature != Feature::kWipeTower &&
         m.feature != Feature::kCustom;
}

double Length(const ToolpathMove& m) {
  return std::hypot(m.to[0] - m.from[0], m.to[1] - m.from[1], m.to[2] - m.from[2]);
}

double BeadWidth(const ToolpathMove& m) { return m.width > 0 ? m.width : kDefaultBeadWidth; }

// The drawn moves' half-pixel sample count and widest bead.
struct SampleCount {
  double samples = 0, widest = kDefaultBeadWidth;
};

SampleCount CountSamples(const Toolpath& path, const PaintSteps& steps, double step_mm,
                         const ObjectFrames* frames) {
  SampleCount c;
  for (std::size_t k = 0; k < path.moves.size(); ++k) {
    const ToolpathMove& m = path.moves[k];
    if (!Drawn(m, steps, k, frames)) continue;
    c.samples += std::max(1.0, std::ceil(Length(m) / step_mm));
    c.widest = std::max(c.widest, BeadWidth(m));
  }
  return c;
}

// The z-buffer of one view: the nearest step at every pixel.
void Splat(const Toolpath& path, const PaintSteps& steps, const Camera& cam, double widest,
           const ObjectFrames* frames, std::vector<float>& depth,
           std::vector<std::int64_t>& step_at) {
  const int panel = cam.size;
  const double step_mm = 0.5 / cam.scale;
  const SampleCount count = CountSamples(path, steps, step_mm, frames);
  const double side = std::min<double>(panel, 2 * std::lround(0.5 * widest * cam.scale) + 1);
  // Samples sit at (j + 0.5) thin along the line of every move's exact samples in file order
  // (thin 1: each move's own (s + 0.5) / samples).
  const double thin = std::max(1.0, count.samples * side * side / kMaxPreviewWrites);
  double before = 0;  // exact samples of the drawn moves before this one
  for (std::size_t k = 0; k < path.moves.size(); ++k) {
    const ToolpathMove& m = path.moves[k];
    if (!Drawn(m, steps, k, frames)) continue;
    const double a = steps.cumulative[k], b = steps.cumulative[k + 1];
    const double samples = std::max(1.0, std::ceil(Length(m) / step_mm));
    const int half = static_cast<int>(std::lround(0.5 * BeadWidth(m) * cam.scale));
    const auto first = static_cast<std::int64_t>(std::ceil(before / thin - 0.5));
    const auto last = static_cast<std::int64_t>(std::ceil((before + samples) / thin - 0.5));
    for (std::int64_t j = first; j < last; ++j) {
      const double f = ((static_cast<double>(j) + 0.5) * thin - before) / samples;
      const double vol = a + f * (b - a);
      const auto t = std::min<std::int64_t>(static_cast<std::int64_t>(vol / steps.step_volume),
                                            steps.count - 1);
      const Vec p{m.from[0] + f * (m.to[0] - m.from[0]), m.from[1] + f * (m.to[1] - m.from[1]),
                  m.from[2] + f * (m.to[2] - m.from[2])};
      const Vec q = cam.Project(p);
      if (!(q[0] > -panel && q[0] < 2.0 * panel && q[1] > -panel && q[1] < 2.0 * panel)) continue;
      const int cx = static_cast<int>(q[0]), cy = static_cast<int>(q[1]);
      for (int y = std::max(0, cy - half); y <= std::min(panel - 1, cy + half); ++y)
        for (int x = std::max(0, cx - half); x <= std::min(panel - 1, cx + half); ++x) {
          const std::size_t i = static_cast<std::size_t>(y) * panel + x;
          if (q[2] < depth[i]) {
            depth[i] = static_cast<float>(q[2]);
            step_at[i] = t;
          }
        }
    }
    before += samples;
  }
}

}  // namespace

Image RenderPreview(const Toolpath& path, const PaintSteps& steps,
                    const std::vector<std::array<double, 3>>& views,
                    const std::vector<const std::vector<float>*>& colors, int panel,
                    const ObjectFrames* frames) {
  if (panel < kMinPreviewPanel || panel > kMaxPreviewPanel)
    throw Error(fmt::format("preview: a panel of {} px is outside [{}, {}]", panel,
                            kMinPreviewPanel, kMaxPreviewPanel));
  Image img;
  img.width = panel * static_cast<int>(colors.size());
  img.height = panel * static_cast<int>(views.size());
  img.rgb.assign(img.Pixels() * 3, 255);
  std::vector<float> depth(static_cast<std::size_t>(panel) * panel);
  std::vector<std::int64_t> step_at(depth.size());
  double widest = kDefaultBeadWidth;
  for (std::size_t k = 0; k < path.moves.size(); ++k)
    if (Drawn(path.moves[k], steps, k, frames)) widest = std::max(widest, BeadWidth(path.moves[k]));
  for (std::size_t v = 0; v < views.size(); ++v) {
    const Camera cam(views[v], steps.box, panel, 0.5 * widest);
    std::fill(depth.begin(), depth.end(), std::numeric_limits<float>::infinity());
    std::fill(step_at.begin(), step_at.end(), -1);
    Splat(path, steps, cam, widest, frames, depth, step_at);
    for (std::size_t c = 0; c < colors.size(); ++c)
      for (int y = 0; y < panel; ++y)
        for (int x = 0; x < panel; ++x) {
          const std::int64_t t = step_at[static_cast<std::size_t>(y) * panel + x];
          if (t < 0) continue;
          const std::size_t o =
              ((v * panel + y) * static_cast<std::size_t>(img.width) + c * panel + x) * 3;
          for (int ch = 0; ch < 3; ++ch) {
            const float s = (*colors[c])[static_cast<std::size_t>(t) * 3 + ch];
            img.rgb[o + ch] =
                static_cast<std::uint8_t>(std::lround(std::clamp(s, 0.0f, 1.0f) * 255));
          }
        }
    if (frames)
      for (std::size_t c = 0; c < colors.size(); ++c)
        for (const ObjectFrame& f : frames->frames)
          DrawBox(img, cam, f.box, static_cast<int>(c) * panel, static_cast<int>(v) * panel);
  }
  return img;
}

Image WithColumnLabels(const Image& image, int panel, const std::vector<std::string>& labels) {
  constexpr int kMargin = 4;
  const int strip = TextHeight(2) + 2 * kMargin;
  Image out;
  out.width = image.width;
  out.height = image.height + strip;
  out.rgb.assign(out.Pixels() * 3, 255);
  std::copy(image.rgb.begin(), image.rgb.end(),
            out.rgb.begin() + static_cast<std::ptrdiff_t>(strip) * out.width * 3);
  for (std::size_t c = 0; c < labels.size(); ++c) {
    const int scale = TextWidth(labels[c], 2) <= panel - 2 * kMargin ? 2 : 1;
    DrawText(out, static_cast<int>(c) * panel + kMargin,
             kMargin + TextHeight(2) - TextHeight(scale), labels[c], scale, {0, 0, 0});
  }
  return out;
}

}  // namespace fusedep
