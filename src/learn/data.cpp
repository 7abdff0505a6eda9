// Procedural training images (layered stripes, checkers, shapes, gradients, noise, strokes) and
// the gamut-mapped, path-ordered data set built from them and from image folders.
#include "learn/data.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include "learn/rng.h"
#include "util/error.h"

namespace fusedep::learn {
namespace {

using Rgb = std::array<double, 3>;

Rgb HsvToRgb(double h, double s, double v) {
  const double c = v * s;
  const double hp = std::fmod(h, 1.0) * 6.0;
  const double x = c * (1 - std::fabs(std::fmod(hp, 2.0) - 1));
  Rgb r{};
  const int k = static_cast<int>(hp);
  switch (k) {
    case 0:
      r = {c, x, 0};
      break;
    case 1:
      r = {x, c, 0};
      break;
    case 2:
      r = {0, c, x};
      break;
    case 3:
      r = {0, x, c};
      break;
    case 4:
      r = {x, 0, c};
      break;
    default:
      r = {c, 0, x};
      break;
  }
  const double m = v - c;
  return {r[0] + m, r[1] + m, r[2] + m};
}

Rgb RandomColor(Rng& rng) {
  const double p = rng.Uniform();
  if (p < 0.35) return HsvToRgb(rng.Uniform(), rng.Uniform(0.5, 1.0), rng.Uniform(0.3, 1.0));
  if (p < 0.5) {
    const double g = rng.Uniform();
    return {g, g, g};
  }
  if (p < 0.6) {  // near black or white: the K and W filaments
    const double g = rng.Chance(0.5) ? rng.Uniform(0, 0.15) : rng.Uniform(0.85, 1.0);
    return {g, g, g};
  }
  return {rng.Uniform(), rng.Uniform(), rng.Uniform()};
}

// A float sRGB canvas; layers paint into it through an optional rectangular region.
struct Canvas {
  int w, h;
  std::vector<double> px;  // w * h * 3
  void Blend(int x, int y, const Rgb& c, double alpha) {
    double* p = &px[(static_cast<std::size_t>(y) * w + x) * 3];
    for (int k = 0; k < 3; ++k) p[k] = (1 - alpha) * p[k] + alpha * c[k];
  }
};

struct Region {
  int x0, y0, x1, y1;  // half-open
};

Region RandomRegion(Rng& rng, int w, int h) {
  if (rng.Chance(0.4)) return {0, 0, w, h};
  const int rw = rng.Int(std::max(2, w / 6), w), rh = rng.Int(std::max(2, h / 6), h);
  const int x0 = rng.Int(0, w - rw), y0 = rng.Int(0, h - rh);
  return {x0, y0, x0 + rw, y0 + rh};
}

// Rotated coordinates of pixel centres.
struct Frame {
  double c, s;
  double U(int x, int y) const { return (x + 0.5) * c + (y + 0.5) * s; }
  double V(int x, int y) const { return -(x + 0.5) * s + (y + 0.5) * c; }
};

Frame RandomFrame(Rng& rng) {
  double angle =
      rng.Chance(0.3) ? rng.Int(0, 3) * std::numbers::pi / 2 : rng.Uniform(0, std::numbers::pi);
  return {std::cos(angle), std::sin(angle)};
}

double RandomPeriod(Rng& rng) {
  // Log-uniform between 2 and 48 px: from the nozzle's delay scale up to smooth bands.
  return std::exp(rng.Uniform(std::log(2.0), std::log(48.0)));
}

void Flat(Canvas& cv, const Region& r, Rng& rng) {
  const Rgb c = RandomColor(rng);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) cv.Blend(x, y, c, 1.0);
}

void Gradient(Canvas& cv, const Region& r, Rng& rng) {
  const Rgb a = RandomColor(rng), b = RandomColor(rng);
  const Frame f = RandomFrame(rng);
  const bool radial = rng.Chance(0.3);
  const double cx = rng.Uniform(r.x0, r.x1), cy = rng.Uniform(r.y0, r.y1);
  double lo = 1e300, hi = -1e300;
  auto param = [&](int x, int y) {
    return radial ? std::hypot(x + 0.5 - cx, y + 0.5 - cy) : f.U(x, y);
  };
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) {
      lo = std::min(lo, param(x, y));
      hi = std::max(hi, param(x, y));
    }
  const double span = std::max(hi - lo, 1e-9);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) {
      const double t = (param(x, y) - lo) / span;
      cv.Blend(x, y, {a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])},
               1.0);
    }
}

void SmoothNoise(Canvas& cv, const Region& r, Rng& rng) {
  const double scale = std::exp(rng.Uniform(std::log(3.0), std::log(40.0)));
  const int gw = static_cast<int>((r.x1 - r.x0) / scale) + 2;
  const int gh = static_cast<int>((r.y1 - r.y0) / scale) + 2;
  std::vector<Rgb> grid(static_cast<std::size_t>(gw) * gh);
  const bool palette = rng.Chance(0.5);  // two colours or free colours
  const Rgb a = RandomColor(rng), b = RandomColor(rng);
  for (auto& g : grid) {
    if (palette) {
      const double t = rng.Uniform();
      g = {a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])};
    } else {
      g = RandomColor(rng);
    }
  }
  const double alpha = rng.Chance(0.5) ? 1.0 : rng.Uniform(0.3, 0.8);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) {
      const double gx = (x - r.x0) / scale, gy = (y - r.y0) / scale;
      const int ix = static_cast<int>(gx), iy = static_cast<int>(gy);
      double fx = gx - ix, fy = gy - iy;
      fx = fx * fx * (3 - 2 * fx);
      fy = fy * fy * (3 - 2 * fy);
      Rgb c{};
      for (int k = 0; k < 3; ++k) {
        const double v00 = grid[iy * gw + ix][k], v10 = grid[iy * gw + ix + 1][k];
        const double v01 = grid[(iy + 1) * gw + ix][k], v11 = grid[(iy + 1) * gw + ix + 1][k];
        c[k] = (1 - fy) * ((1 - fx) * v00 + fx * v10) + fy * ((1 - fx) * v01 + fx * v11);
      }
      cv.Blend(x, y, c, alpha);
    }
}

void Stripes(Canvas& cv, const Region& r, Rng& rng) {
  const Rgb a = RandomColor(rng), b = RandomColor(rng);
  const Frame f = RandomFrame(rng);
  const double period = RandomPeriod(rng), phase = rng.Uniform(0, period);
  const double duty = rng.Uniform(0.2, 0.8);
  const bool smooth = rng.Chance(0.25);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) {
      const double u = (f.U(x, y) + phase) / period;
      const double frac = u - std::floor(u);
      const double t = smooth ? 0.5 + 0.5 * std::sin(2 * std::numbers::pi * u) : (frac < duty);
      cv.Blend(x, y, {a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])},
               1.0);
    }
}

void Checkers(Canvas& cv, const Region& r, Rng& rng) {
  const Rgb a = RandomColor(rng), b = RandomColor(rng);
  const Frame f = RandomFrame(rng);
  const double pu = RandomPeriod(rng);
  const double pv = rng.Chance(0.5) ? pu : RandomPeriod(rng);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) {
      const auto iu = static_cast<long long>(std::floor(f.U(x, y) / pu));
      const auto iv = static_cast<long long>(std::floor(f.V(x, y) / pv));
      cv.Blend(x, y, ((iu + iv) & 1) ? a : b, 1.0);
    }
}

void Shapes(Canvas& cv, const Region& r, Rng& rng) {
  const int count = rng.Int(1, 12);
  for (int s = 0; s < count; ++s) {
    const Rgb c = RandomColor(rng);
    const int kind = rng.Int(0, 2);
    const double cx = rng.Uniform(r.x0, r.x1), cy = rng.Uniform(r.y0, r.y1);
    const double size = std::exp(rng.Uniform(std::log(2.0), std::log(0.5 * cv.w)));
    const Frame f = RandomFrame(rng);
    const double aspect = rng.Uniform(0.2, 1.0);
    // Triangle vertices, for kind 2.
    std::array<double, 6> tri{};
    for (int k = 0; k < 3; ++k) {
      tri[2 * k] = cx + rng.Uniform(-size, size);
      tri[2 * k + 1] = cy + rng.Uniform(-size, size);
    }
    for (int y = r.y0; y < r.y1; ++y)
      for (int x = r.x0; x < r.x1; ++x) {
        const double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
        bool inside = false;
        if (kind == 0) {
          inside = dx * dx + dy * dy * (1 / (aspect * aspect)) <= size * size;
        } else if (kind == 1) {
          const double u = dx * f.c + dy * f.s, v = -dx * f.s + dy * f.c;
          inside = std::fabs(u) <= size && std::fabs(v) <= size * aspect;
        } else {
          const double px = x + 0.5, py = y + 0.5;
          double sign[3];
          for (int k = 0; k < 3; ++k) {
            const double ax = tri[2 * k], ay = tri[2 * k + 1];
            const double bx = tri[(2 * k + 2) % 6], by = tri[(2 * k + 3) % 6];
            sign[k] = (bx - ax) * (py - ay) - (by - ay) * (px - ax);
          }
          inside = (sign[0] >= 0 && sign[1] >= 0 && sign[2] >= 0) ||
                   (sign[0] <= 0 && sign[1] <= 0 && sign[2] <= 0);
        }
        if (inside) cv.Blend(x, y, c, 1.0);
      }
  }
}

void Strokes(Canvas& cv, const Region& r, Rng& rng) {
  // Text-like: short random-walk strokes of width 1-3 px, one ink colour, like glyphs.
  const Rgb ink = rng.Chance(0.6) ? Rgb{0.05, 0.05, 0.05} : RandomColor(rng);
  const int strokes = rng.Int(3, 40);
  const double width = rng.Uniform(0.6, 1.8);
  for (int s = 0; s < strokes; ++s) {
    double x = rng.Uniform(r.x0, r.x1), y = rng.Uniform(r.y0, r.y1);
    double heading = rng.Int(0, 7) * std::numbers::pi / 4;
    const int segments = rng.Int(1, 4);
    for (int g = 0; g < segments; ++g) {
      const double len = rng.Uniform(2, 12);
      const double x2 = x + len * std::cos(heading), y2 = y + len * std::sin(heading);
      const int x_lo = std::max(r.x0, static_cast<int>(std::min(x, x2) - width - 1));
      const int x_hi = std::min(r.x1, static_cast<int>(std::max(x, x2) + width + 2));
      const int y_lo = std::max(r.y0, static_cast<int>(std::min(y, y2) - width - 1));
      const int y_hi = std::min(r.y1, static_cast<int>(std::max(y, y2) + width + 2));
      for (int py = y_lo; py < y_hi; ++py)
        for (int px = x_lo; px < x_hi; ++px) {
          // Distance from the pixel centre to the segment.
          const double vx = x2 - x, vy = y2 - y;
          const double wx = px + 0.5 - x, wy = py + 0.5 - y;
          const double t = std::clamp((vx * wx + vy * wy) / (vx * vx + vy * vy), 0.0, 1.0);
          if (std::hypot(wx - t * vx, wy - t * vy) <= width) cv.Blend(px, py, ink, 1.0);
        }
      x = x2;
      y = y2;
      heading += rng.Int(-2, 2) * std::numbers::pi / 4;
    }
  }
}

void PixelNoise(Canvas& cv, Rng& rng) {
  const double amplitude = rng.Uniform(0.02, 0.15);
  for (double& v : cv.px) v += amplitude * (rng.Uniform() + rng.Uniform() - 1.0);
}

}  // namespace

Image ProceduralImage(std::uint64_t seed, int width, int height) {
  CheckImageSize(width, height, "procedural image");
  Rng rng(seed * 0x2545f4914f6cdd1dull + 0x1234567);
  Canvas cv{width, height, std::vector<double>(static_cast<std::size_t>(width) * height * 3, 0.5)};
  const Region all{0, 0, width, height};
  switch (rng.Int(0, 2)) {
    case 0:
      Flat(cv, all, rng);
      break;
    case 1:
      Gradient(cv, all, rng);
      break;
    default:
      SmoothNoise(cv, all, rng);
      break;
  }
  const int layers = rng.Int(1, 5);
  for (int l = 0; l < layers; ++l) {
    const Region r = RandomRegion(rng, width, height);
    switch (rng.Int(0, 6)) {
      case 0:
        Stripes(cv, r, rng);
        break;
      case 1:
        Checkers(cv, r, rng);
        break;
      case 2:
        Shapes(cv, r, rng);
        break;
      case 3:
        Strokes(cv, r, rng);
        break;
      case 4:
        Gradient(cv, r, rng);
        break;
      case 5:
        SmoothNoise(cv, r, rng);
        break;
      default:
        Shapes(cv, r, rng);
        break;
    }
  }
  if (rng.Chance(0.3)) PixelNoise(cv, rng);
  Image out;
  out.width = width;
  out.height = height;
  out.rgb.resize(cv.px.size());
  for (std::size_t i = 0; i < cv.px.size(); ++i)
    out.rgb[i] = static_cast<std::uint8_t>(std::lround(std::clamp(cv.px[i], 0.0, 1.0) * 255.0));
  return out;
}

TrainingImage MapTrainingImage(const GamutMap& gamut, const Image& image, std::string name,
                               int threads) {
  GamutMapped mapped = gamut.Map(image, threads);
  TrainingImage t;
  t.name = std::move(name);
  t.width = mapped.width;
  t.height = mapped.height;
  t.lab = std::move(mapped.lab);
  t.srgb = std::move(mapped.srgb);
  t.inverse = std::move(mapped.mixtures.w);
  return t;
}

void Dataset::Add(TrainingImage image) {
  const int n = image.width * image.height > 0
                    ? static_cast<int>(image.inverse.size() /
                                       (static_cast<std::size_t>(image.width) * image.height))
                    : 0;
  if (materials_ != 0 && n != materials_)
    throw Error(fmt::format("training image {}: {} materials, the data set has {}", image.name, n,
                            materials_));
  materials_ = n;
  images_.push_back(std::move(image));
}

Dataset Dataset::Build(const GamutMap& gamut, std::uint64_t seed, int count, int size,
                       const std::vector<std::string>& folders, int folder_width, int threads) {
  Dataset d;
  for (int i = 0; i < count; ++i) {
    const std::uint64_t image_seed = seed * 1000003ull + static_cast<std::uint64_t>(i);
    d.Add(MapTrainingImage(gamut, ProceduralImage(image_seed, size, size),
                           fmt::format("procedural-{}", image_seed), threads));
  }
  for (const auto& folder : folders) {
    std::error_code ec;
    if (!std::filesystem::is_directory(folder, ec))
      throw Error(fmt::format("training image folder {} does not exist", folder));
    std::vector<std::filesystem::path> files;
    for (const auto& entry : std::filesystem::directory_iterator(folder, ec)) {
      std::string ext = entry.path().extension().string();
      std::transform(ext.begin(), ext.end(), ext.begin(),
                     [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
      if (entry.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg"))
        files.push_back(entry.path());
    }
    if (ec)
      throw Error(fmt::format("cannot list training image folder {}: {}", folder, ec.message()));
    std::sort(files.begin(), files.end());
    for (const auto& f : files)
      d.Add(
          MapTrainingImage(gamut, ResizeToWidth(LoadImage(f), folder_width), f.string(), threads));
  }
  if (d.size() == 0) throw Error("the training data set is empty");
  return d;
}

void Dataset::CutCrop(std::size_t index, int x0, int y0, int w, int h, Crop& out) const {
  const TrainingImage& img = images_.at(index);
  if (x0 < 0 || y0 < 0 || x0 + w > img.width || y0 + h > img.height)
    throw Error(fmt::format("crop {}x{} at ({}, {}) does not fit image {} ({}x{})", w, h, x0, y0,
                            img.name, img.width, img.height));
  const std::size_t steps = static_cast<std::size_t>(w) * h;
  const int n = materials_;
  out.width = w;
  out.height = h;
  out.lab.resize(steps * 3);
  out.srgb.resize(steps * 3);
  out.inverse.resize(steps * n);
  std::size_t s = 0;
  for (int row = 0; row < h; ++row)
    for (int k = 0; k < w; ++k, ++s) {
      const int col = (row % 2 == 0) ? k : w - 1 - k;  // serpentine, as Path::Serpentine
      const std::size_t p = static_cast<std::size_t>(y0 + row) * img.width + (x0 + col);
      for (int c = 0; c < 3; ++c) {
        out.lab[s * 3 + c] = img.lab[p * 3 + c];
        out.srgb[s * 3 + c] = img.srgb[p * 3 + c];
      }
      for (int i = 0; i < n; ++i) out.inverse[s * n + i] = img.inverse[p * n + i];
    }
}

}  // namespace fusedep::learn
