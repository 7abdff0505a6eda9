// Tests of the evaluation figures: the high-frequency region (planted texture, brute force),
// strip geometry, nearest-neighbour insets, outlines, the error colour scale and legend.
#include "eval/figures.h"

#include <gtest/gtest.h>

#include <cmath>

#include "color/color_space.h"
#include "util/error.h"

namespace fusedep {
namespace {

using Rgb = std::array<std::uint8_t, 3>;

Image Flat(int w, int h, std::uint8_t v) {
  Image img;
  img.width = w;
  img.height = h;
  img.rgb.assign(img.Pixels() * 3, v);
  return img;
}

Image Noise(int w, int h, unsigned seed) {
  Image img = Flat(w, h, 0);
  for (auto& v : img.rgb) {
    seed = seed * 1664525u + 1013904223u;
    v = static_cast<std::uint8_t>(seed >> 24);
  }
  return img;
}

Rgb At(const Image& img, int x, int y) {
  const std::uint8_t* p = &img.rgb[(static_cast<std::size_t>(y) * img.width + x) * 3];
  return {p[0], p[1], p[2]};
}

void Set(Image& img, int x, int y, Rgb c) {
  std::uint8_t* p = &img.rgb[(static_cast<std::size_t>(y) * img.width + x) * 3];
  p[0] = c[0];
  p[1] = c[1];
  p[2] = c[2];
}

// The energy of one window by its definition, pair by pair.
std::int64_t WindowEnergy(const Image& img, int x0, int y0, int s) {
  std::int64_t e = 0;
  auto d2 = [&](int ax, int ay, int bx, int by) {
    std::int64_t sum = 0;
    const Rgb a = At(img, ax, ay), b = At(img, bx, by);
    for (int c = 0; c < 3; ++c) sum += (int{a[c]} - int{b[c]}) * (int{a[c]} - int{b[c]});
    return sum;
  };
  for (int y = y0; y < y0 + s; ++y)
    for (int x = x0; x < x0 + s; ++x) {
      if (x + 1 < x0 + s) e += d2(x, y, x + 1, y);
      if (y + 1 < y0 + s) e += d2(x, y, x, y + 1);
    }
  return e;
}

TEST(FiguresTest, RegionFindsAPlantedTexture) {
  Image img = Flat(64, 48, 128);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x)
      Set(img, 37 + x, 20 + y, (x + y) % 2 ? Rgb{255, 0, 255} : Rgb{0, 255, 0});
  const Region r = HighFrequencyRegion(img, 8);
  EXPECT_EQ(r.x, 37);
  EXPECT_EQ(r.y, 20);
  EXPECT_EQ(r.size, 8);
}

TEST(FiguresTest, RegionIsTheBruteForceMaximumFirstInRasterOrder) {
  for (unsigned seed : {1u, 2u, 3u}) {
    const Image img = Noise(23, 17, seed);
    for (int s : {1, 2, 6, 17}) {
      std::int64_t best = -1;
      int bx = 0, by = 0;
      for (int y = 0; y + s <= img.height; ++y)
        for (int x = 0; x + s <= img.width; ++x) {
          const std::int64_t e = WindowEnergy(img, x, y, s);
          if (e > best) {
            best = e;
            bx = x;
            by = y;
          }
        }
      const Region r = HighFrequencyRegion(img, s);
      EXPECT_EQ(r.x, bx) << seed << " " << s;
      EXPECT_EQ(r.y, by) << seed << " " << s;
      EXPECT_EQ(r.size, s);
    }
  }
}

TEST(FiguresTest, RegionClampsItsSizeAndBreaksTiesToTheTopLeft) {
  const Region flat = HighFrequencyRegion(Flat(30, 20, 7), 5);
  EXPECT_EQ(flat.x, 0);
  EXPECT_EQ(flat.y, 0);
  const Region big = HighFrequencyRegion(Noise(30, 20, 9), 100);
  EXPECT_EQ(big.size, 20);
  EXPECT_EQ(big.y, 0);
  EXPECT_LE(big.x + big.size, 30);
  EXPECT_THROW(HighFrequencyRegion(Flat(4, 4, 0), 0), Error);
  EXPECT_THROW(HighFrequencyRegion(Image{}, 3), Error);
}

TEST(FiguresTest, InsetZoomFitsTheColumn) {
  EXPECT_EQ(InsetZoom(40, 8), 5);
  EXPECT_EQ(InsetZoom(256, 51), 5);
  EXPECT_EQ(InsetZoom(41, 8), 5);
  EXPECT_EQ(InsetZoom(7, 8), 1);
}

TEST(FiguresTest, StripGeometryInsetsAndOutlines) {
  const Region region{5, 7, 8};
  std::vector<Panel> panels = {
      {"target", Noise(40, 30, 1)}, {"naive", Noise(40, 30, 2)}, {"delay", Noise(40, 30, 3)}};
  const Image strip = ComparisonStrip(panels, region);
  const StripLayout l = ComparisonStripLayout(3, 40, 30, region);
  ASSERT_EQ(strip.width, l.width);
  ASSERT_EQ(strip.height, l.height);
  EXPECT_EQ(l.zoom, 5);
  EXPECT_EQ(l.inset_side, 40);
  EXPECT_EQ(l.column_width, 40);
  EXPECT_EQ(strip.width, 8 + 3 * (40 + 8));
  EXPECT_GE(l.panel_top, l.label_height);
  EXPECT_EQ(l.inset_top, l.panel_top + 30 + 8);
  for (int i = 0; i < 3; ++i) {
    const Image& src = panels[i].image;
    const int left = l.ColumnLeft(i);
    // The inset: every pixel is the source pixel it enlarges.
    for (int y = 0; y < l.inset_side; ++y)
      for (int x = 0; x < l.inset_side; ++x)
        ASSERT_EQ(At(strip, left + x, l.inset_top + y),
                  At(src, region.x + x / l.zoom, region.y + y / l.zoom))
            << i << " " << x << " " << y;
    // The full view: the region itself untouched, a black ring then a white one around it, the
    // rest of the panel as it was.
    for (int y = 0; y < 30; ++y)
      for (int x = 0; x < 40; ++x) {
        const int dx = std::max(region.x - x, x - (region.x + region.size - 1));
        const int dy = std::max(region.y - y, y - (region.y + region.size - 1));
        const int d = std::max(dx, dy);  // Chebyshev distance outside the region (<= 0 inside)
        const Rgb got = At(strip, left + x, l.panel_top + y);
        if (d == 1)
          ASSERT_EQ(got, (Rgb{0, 0, 0})) << x << " " << y;
        else if (d == 2)
          ASSERT_EQ(got, (Rgb{255, 255, 255})) << x << " " << y;
        else
          ASSERT_EQ(got, At(src, x, y)) << x << " " << y;
      }
  }
}

TEST(FiguresTest, LabelsAreDrawnInTheirBand) {
  const Region region{0, 0, 4};
  const Image labelled = ComparisonStrip({{"target", Flat(40, 30, 200)}}, region);
  const Image blank = ComparisonStrip({{"", Flat(40, 30, 200)}}, region);
  const StripLayout l = ComparisonStripLayout(1, 40, 30, region);
  int dark_labelled = 0, dark_blank = 0;
  for (int y = 0; y < l.panel_top; ++y)
    for (int x = 0; x < l.width; ++x) {
      dark_labelled += At(labelled, x, y)[0] < 128;
      dark_blank += At(blank, x, y)[0] < 128;
    }
  EXPECT_GT(dark_labelled, 20);
  EXPECT_EQ(dark_blank, 0);
  EXPECT_GT(TextWidth("target", 2), TextWidth("target", 1));
  EXPECT_EQ(TextHeight(2), 2 * TextHeight(1));
}

TEST(FiguresTest, StripRejectsMismatchedPanelsAndRegions) {
  EXPECT_THROW(ComparisonStrip({}, Region{0, 0, 2}), Error);
  EXPECT_THROW(ComparisonStrip({{"a", Flat(10, 10, 0)}, {"b", Flat(10, 11, 0)}}, Region{0, 0, 2}),
               Error);
  EXPECT_THROW(ComparisonStrip({{"a", Flat(10, 10, 0)}}, Region{8, 0, 4}), Error);
  EXPECT_THROW(ComparisonStrip({{"a", Flat(10, 10, 0)}}, Region{0, 0, 0}), Error);
}

double Lightness(Rgb c) {
  return color::SrgbToLab(color::Vec3<double>{c[0] / 255.0, c[1] / 255.0, c[2] / 255.0})[0];
}

TEST(FiguresTest, ErrorColourLightnessRisesWithTheError) {
  double previous = -1;
  for (int i = 0; i <= 40; ++i) {
    const double l = Lightness(ErrorColor(i / 40.0));
    EXPECT_GT(l, previous) << i;
    previous = l;
  }
  EXPECT_LT(Lightness(ErrorColor(0)), 15);
  EXPECT_GT(Lightness(ErrorColor(1)), 90);
  EXPECT_EQ(ErrorColor(-3), ErrorColor(0));
  EXPECT_EQ(ErrorColor(std::nan("")), ErrorColor(0));
  EXPECT_EQ(ErrorColor(7), ErrorColor(1));
}

TEST(FiguresTest, ErrorMapAppliesTheScale) {
  const std::vector<float> v = {0, 5, 10, 40, std::nanf(""), -1};
  const Image m = ErrorMap(v, 3, 2, 10);
  EXPECT_EQ(m.width, 3);
  EXPECT_EQ(m.height, 2);
  EXPECT_EQ(At(m, 0, 0), ErrorColor(0));
  EXPECT_EQ(At(m, 1, 0), ErrorColor(0.5));
  EXPECT_EQ(At(m, 2, 0), ErrorColor(1));
  EXPECT_EQ(At(m, 0, 1), ErrorColor(1));  // saturates above the scale
  EXPECT_EQ(At(m, 1, 1), ErrorColor(0));
  EXPECT_NE(At(m, 1, 0), At(m, 2, 0));
  EXPECT_THROW(ErrorMap(v, 2, 2, 10), Error);
  EXPECT_THROW(ErrorMap(v, 3, 2, 0), Error);
}

TEST(FiguresTest, ErrorScaleIsANiceQuantile) {
  std::vector<float> ramp;
  for (int i = 0; i < 100; ++i) ramp.push_back(static_cast<float>(i));
  EXPECT_DOUBLE_EQ(ErrorScaleMax(ramp, 0.99), 100.0);  // the 99th of 0..99 is 98
  EXPECT_DOUBLE_EQ(ErrorScaleMax(ramp, 0.5), 50.0);    // 49 -> 50
  EXPECT_DOUBLE_EQ(ErrorScaleMax(std::vector<float>{0.3f}), 0.5);
  EXPECT_DOUBLE_EQ(ErrorScaleMax(std::vector<float>{2.0f}), 2.0);
  EXPECT_DOUBLE_EQ(ErrorScaleMax(std::vector<float>{7.0f}), 10.0);
  EXPECT_DOUBLE_EQ(ErrorScaleMax(std::vector<float>{13.0f}), 20.0);
  EXPECT_DOUBLE_EQ(ErrorScaleMax(std::vector<float>{0, 0}), 1.0);
  EXPECT_DOUBLE_EQ(ErrorScaleMax(std::vector<float>{}), 1.0);
}

TEST(FiguresTest, ErrorStripHasTheMapsAndALegend) {
  const int w = 30, h = 40;
  std::vector<ErrorPanel> panels(2);
  for (int k = 0; k < 2; ++k) {
    panels[k].label = k ? "delay" : "naive";
    for (int i = 0; i < w * h; ++i)
      panels[k].values.push_back(static_cast<float>((i * (k + 1)) % 25));
  }
  const StripOptions o;
  const Image strip = ErrorStrip(panels, w, h, 20, o);
  const StripLayout l = ComparisonStripLayout(1, w, h, Region{0, 0, 1}, o);
  const int top = l.panel_top;  // same label band as a comparison strip
  EXPECT_EQ(strip.height, top + h + o.gap);
  const int legend_x = o.gap + 2 * (w + o.gap);
  EXPECT_GT(strip.width, legend_x + 14);
  for (int k = 0; k < 2; ++k) {
    const Image m = ErrorMap(panels[k].values, w, h, 20);
    const int left = o.gap + k * (w + o.gap);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) ASSERT_EQ(At(strip, left + x, top + y), At(m, x, y));
  }
  EXPECT_EQ(At(strip, legend_x + 7, top), ErrorColor(1));
  EXPECT_EQ(At(strip, legend_x + 7, top + h - 1), ErrorColor(0));
  EXPECT_THROW(ErrorStrip({}, w, h, 20), Error);
  EXPECT_THROW(ErrorStrip(panels, w, h + 1, 20), Error);
  EXPECT_THROW(ErrorStrip(panels, w, h, 0), Error);
}

}  // namespace
}  // namespace fusedep
