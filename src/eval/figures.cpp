// Evaluation figures: high-frequency region search, comparison strips, error maps, text labels.
#include "eval/figures.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "util/error.h"

// stb_easy_font is a header of static functions; it is not written for -Wall -Wextra.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#pragma GCC diagnostic ignored "-Wshadow"
#include <stb/stb_easy_font.h>
#pragma GCC diagnostic pop

namespace fusedep {
namespace {

using Rgb = std::array<std::uint8_t, 3>;
constexpr Rgb kWhite = {255, 255, 255};
constexpr Rgb kBlack = {0, 0, 0};

// The font's glyphs span 9 font pixels from the top of the line to the bottom of descenders.
constexpr int kGlyphHeight = 9;
// Padding above and below a label inside its band.
constexpr int kLabelPad = 3;
// Width of the error legend's colour bar.
constexpr int kLegendBar = 14;

Image Blank(int width, int height) {
  CheckImageSize(width, height, "figure");
  Image img;
  img.width = width;
  img.height = height;
  img.rgb.assign(img.Pixels() * 3, 255);
  return img;
}

void Put(Image& img, int x, int y, Rgb c) {
  if (x < 0 || y < 0 || x >= img.width || y >= img.height) return;
  std::uint8_t* p = &img.rgb[(static_cast<std::size_t>(y) * img.width + x) * 3];
  p[0] = c[0];
  p[1] = c[1];
  p[2] = c[2];
}

void FillRect(Image& img, int x0, int y0, int x1, int y1, Rgb c) {  // [x0, x1) x [y0, y1)
  for (int y = std::max(0, y0); y < std::min(img.height, y1); ++y)
    for (int x = std::max(0, x0); x < std::min(img.width, x1); ++x) Put(img, x, y, c);
}

// The ring of pixels at Chebyshev distance `d` outside [x, x + w) x [y, y + h), clipped to the
// clip rectangle [cx0, cx1) x [cy0, cy1).
void Ring(Image& img, int x, int y, int w, int h, int d, Rgb c, int cx0, int cy0, int cx1,
          int cy1) {
  auto put = [&](int px, int py) {
    if (px >= cx0 && px < cx1 && py >= cy0 && py < cy1) Put(img, px, py, c);
  };
  for (int px = x - d; px < x + w + d; ++px) {
    put(px, y - d);
    put(px, y + h - 1 + d);
  }
  for (int py = y - d; py < y + h + d; ++py) {
    put(x - d, py);
    put(x + w - 1 + d, py);
  }
}

void Blit(Image& dst, const Image& src, int x0, int y0) {
  for (int y = 0; y < src.height; ++y)
    for (int x = 0; x < src.width; ++x) {
      const std::uint8_t* p = &src.rgb[(static_cast<std::size_t>(y) * src.width + x) * 3];
      Put(dst, x0 + x, y0 + y, {p[0], p[1], p[2]});
    }
}

std::string Printable(const std::string& text) {
  std::string s = text;
  for (char& c : s)
    if (c < 32 || c > 126) c = '?';
  return s;
}

int LabelScale(const StripOptions& o, int panel_width) {
  if (o.text_scale > 0) return o.text_scale;
  return panel_width >= 160 ? 2 : 1;
}

void CheckOptions(const StripOptions& o) {
  if (o.gap < 2) throw Error(fmt::format("figure: gap {} must be at least 2 px", o.gap));
  if (o.zoom < 0) throw Error(fmt::format("figure: zoom {} must be >= 0", o.zoom));
  if (o.text_scale < 0)
    throw Error(fmt::format("figure: text scale {} must be >= 0", o.text_scale));
}

}  // namespace

int TextHeight(int scale) { return kGlyphHeight * scale; }

int TextWidth(const std::string& text, int scale) {
  std::string s = Printable(text);
  return stb_easy_font_width(s.data()) * scale;
}

int DrawText(Image& image, int x, int y, const std::string& text, int scale, Rgb color) {
  if (scale < 1) throw Error(fmt::format("text scale {} must be >= 1", scale));
  std::string s = Printable(text);
  // About 270 bytes of vertices a character (stb_easy_font.h); a margin on top.
  std::vector<char> buffer(s.size() * 400 + 1024);
  const int quads =
      stb_easy_font_print(0, 0, s.data(), nullptr, buffer.data(), static_cast<int>(buffer.size()));
  for (int q = 0; q < quads; ++q) {
    float x0 = 1e30f, y0 = 1e30f, x1 = -1e30f, y1 = -1e30f;
    for (int v = 0; v < 4; ++v) {
      float p[2];
      std::memcpy(p, buffer.data() + (q * 4 + v) * 16, sizeof p);  // x, y of a 16-byte vertex
      x0 = std::min(x0, p[0]);
      x1 = std::max(x1, p[0]);
      y0 = std::min(y0, p[1]);
      y1 = std::max(y1, p[1]);
    }
    FillRect(image, x + static_cast<int>(std::lround(x0 * scale)),
             y + static_cast<int>(std::lround(y0 * scale)),
             x + static_cast<int>(std::lround(x1 * scale)),
             y + static_cast<int>(std::lround(y1 * scale)), color);
  }
  return stb_easy_font_width(s.data()) * scale;
}

Region HighFrequencyRegion(const Image& image, int size) {
  if (image.width < 1 || image.height < 1 || image.rgb.size() != image.Pixels() * 3)
    throw Error("high-frequency region: empty or inconsistent image");
  if (size < 1) throw Error(fmt::format("high-frequency region: size {} must be >= 1", size));
  const int w = image.width, h = image.height;
  const int s = std::min({size, w, h});
  // Energy of each horizontal pair (x, y)-(x+1, y) and vertical pair (x, y)-(x, y+1), as
  // prefix sums over a (w + 1) x (h + 1) table: P(x, y) = sum over [0, x) x [0, y).
  auto pixel = [&](int x, int y) { return &image.rgb[(static_cast<std::size_t>(y) * w + x) * 3]; };
  auto pair = [](const std::uint8_t* a, const std::uint8_t* b) {
    std::int64_t e = 0;
    for (int c = 0; c < 3; ++c) {
      const int d = int{a[c]} - int{b[c]};
      e += d * d;
    }
    return e;
  };
  const std::size_t stride = static_cast<std::size_t>(w) + 1;
  std::vector<std::int64_t> ph(stride * (h + 1), 0), pv(stride * (h + 1), 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const std::int64_t eh = x + 1 < w ? pair(pixel(x, y), pixel(x + 1, y)) : 0;
      const std::int64_t ev = y + 1 < h ? pair(pixel(x, y), pixel(x, y + 1)) : 0;
      const std::size_t i = (y + 1) * stride + (x + 1);
      ph[i] = eh + ph[i - 1] + ph[i - stride] - ph[i - stride - 1];
      pv[i] = ev + pv[i - 1] + pv[i - stride] - pv[i - stride - 1];
    }
  auto box = [&](const std::vector<std::int64_t>& p, int x0, int y0, int x1, int y1) {
    if (x1 <= x0 || y1 <= y0) return std::int64_t{0};  // [x0, x1) x [y0, y1)
    return p[y1 * stride + x1] - p[y0 * stride + x1] - p[y1 * stride + x0] + p[y0 * stride + x0];
  };
  Region best{0, 0, s};
  std::int64_t best_energy = -1;
  for (int y = 0; y + s <= h; ++y)
    for (int x = 0; x + s <= w; ++x) {
      // Pairs whose both pixels are inside: horizontal starts x .. x+s-2, vertical y .. y+s-2.
      const std::int64_t e = box(ph, x, y, x + s - 1, y + s) + box(pv, x, y, x + s, y + s - 1);
      if (e > best_energy) {
        best_energy = e;
        best = {x, y, s};
      }
    }
  return best;
}

int InsetZoom(int width, int region_size) {
  if (region_size < 1) throw Error("inset zoom: region size must be >= 1");
  return std::max(1, width / region_size);
}

StripLayout ComparisonStripLayout(int panels, int panel_width, int panel_height,
                                  const Region& region, const StripOptions& o) {
  CheckOptions(o);
  if (panels < 1) throw Error("comparison strip: no panels");
  StripLayout l;
  l.gap = o.gap;
  l.zoom = o.zoom > 0 ? o.zoom : InsetZoom(panel_width, region.size);
  l.inset_side = l.zoom * region.size;
  l.column_width = std::max(panel_width, l.inset_side);
  l.label_height = TextHeight(LabelScale(o, panel_width)) + 2 * kLabelPad;
  l.width = o.gap + panels * (l.column_width + o.gap);
  l.panel_top = o.gap + l.label_height;
  l.inset_top = l.panel_top + panel_height + o.gap;
  l.height = l.inset_top + l.inset_side + o.gap;
  return l;
}

Image ComparisonStrip(const std::vector<Panel>& panels, const Region& region,
                      const StripOptions& o) {
  if (panels.empty()) throw Error("comparison strip: no panels");
  const int w = panels[0].image.width, h = panels[0].image.height;
  for (const Panel& p : panels)
    if (p.image.width != w || p.image.height != h || p.image.rgb.size() != p.image.Pixels() * 3)
      throw Error(fmt::format("comparison strip: panel '{}' is {}x{} px, the first {}x{} px",
                              p.label, p.image.width, p.image.height, w, h));
  if (region.size < 1 || region.x < 0 || region.y < 0 || region.x + region.size > w ||
      region.y + region.size > h)
    throw Error(fmt::format("comparison strip: region {}x{}+{}+{} is not inside the {}x{} panels",
                            region.size, region.size, region.x, region.y, w, h));
  const StripLayout l = ComparisonStripLayout(static_cast<int>(panels.size()), w, h, region, o);
  const int scale = LabelScale(o, w);
  Image strip = Blank(l.width, l.height);
  for (std::size_t i = 0; i < panels.size(); ++i) {
    const Image& src = panels[i].image;
    const int left = l.ColumnLeft(static_cast<int>(i));
    const int px = left + (l.column_width - w) / 2;
    DrawText(strip, left, o.gap + kLabelPad, panels[i].label, scale, kBlack);
    Blit(strip, src, px, l.panel_top);
    // The region's outline just outside it (black, then white), drawn only over the panel.
    for (int d = 1; d <= 2; ++d)
      Ring(strip, px + region.x, l.panel_top + region.y, region.size, region.size, d,
           d == 1 ? kBlack : kWhite, px, l.panel_top, px + w, l.panel_top + h);
    const int ix = left + (l.column_width - l.inset_side) / 2;
    for (int y = 0; y < l.inset_side; ++y)
      for (int x = 0; x < l.inset_side; ++x) {
        const std::uint8_t* p =
            &src.rgb[(static_cast<std::size_t>(region.y + y / l.zoom) * w + region.x + x / l.zoom) *
                     3];
        Put(strip, ix + x, l.inset_top + y, {p[0], p[1], p[2]});
      }
    Ring(strip, ix, l.inset_top, l.inset_side, l.inset_side, 1, kBlack, 0, 0, l.width, l.height);
  }
  return strip;
}

std::array<std::uint8_t, 3> ErrorColor(double t) {
  // Anchors chosen for increasing lightness: dark blue, violet, magenta, orange, pale yellow.
  static constexpr double kAnchors[5][3] = {
      {12, 16, 60}, {70, 40, 150}, {180, 50, 120}, {240, 130, 40}, {255, 240, 170}};
  if (!(t > 0)) t = 0;  // also NaN
  if (t > 1) t = 1;
  const double f = t * 4;
  const int k = std::min(3, static_cast<int>(f));
  const double u = f - k;
  std::array<std::uint8_t, 3> c;
  for (int i = 0; i < 3; ++i)
    c[i] = static_cast<std::uint8_t>(
        std::lround(kAnchors[k][i] + u * (kAnchors[k + 1][i] - kAnchors[k][i])));
  return c;
}

Image ErrorMap(std::span<const float> values, int width, int height, double max) {
  CheckImageSize(width, height, "error map");
  if (values.size() != static_cast<std::size_t>(width) * height)
    throw Error(fmt::format("error map: {} values for {}x{} px", values.size(), width, height));
  if (!(max > 0)) throw Error(fmt::format("error map: scale maximum {} must be > 0", max));
  Image img = Blank(width, height);
  for (std::size_t i = 0; i < values.size(); ++i) {
    const auto c = ErrorColor(values[i] / max);
    std::copy(c.begin(), c.end(), img.rgb.begin() + static_cast<std::ptrdiff_t>(3 * i));
  }
  return img;
}

double ErrorScaleMax(std::span<const float> values, double q) {
  if (!(q > 0 && q <= 1)) throw Error(fmt::format("error scale: quantile {} not in (0, 1]", q));
  std::vector<float> v;
  v.reserve(values.size());
  for (float x : values)
    if (std::isfinite(x)) v.push_back(x);
  if (v.empty()) return 1;
  const std::size_t k =
      std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(q * v.size())) - 1);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  const double top = v[k];
  if (!(top > 0)) return 1;
  const double decade = std::pow(10.0, std::floor(std::log10(top)));
  const double m = top / decade;
  const double nice = m <= 1 ? 1 : m <= 2 ? 2 : m <= 5 ? 5 : 10;
  return nice * decade;
}

Image ErrorStrip(const std::vector<ErrorPanel>& panels, int width, int height, double max,
                 const StripOptions& o) {
  CheckOptions(o);
  if (panels.empty()) throw Error("error strip: no panels");
  if (!(max > 0)) throw Error(fmt::format("error strip: scale maximum {} must be > 0", max));
  const int scale = LabelScale(o, width);
  const int label_height = TextHeight(scale) + 2 * kLabelPad;
  const int top = o.gap + label_height;
  const int n = static_cast<int>(panels.size());
  const int legend_x = o.gap + n * (width + o.gap);
  const std::string tick_max = fmt::format("{:g}", max), tick_mid = fmt::format("{:g}", max / 2);
  const int tick_width =
      std::max({TextWidth(tick_max, scale), TextWidth(tick_mid, scale), TextWidth("dE76", scale)});
  Image strip = Blank(legend_x + kLegendBar + 4 + tick_width + o.gap, top + height + o.gap);
  for (int i = 0; i < n; ++i) {
    const int left = o.gap + i * (width + o.gap);
    DrawText(strip, left, o.gap + kLabelPad, panels[i].label, scale, kBlack);
    Blit(strip, ErrorMap(panels[i].values, width, height, max), left, top);
  }
  // Legend: max at the top row, 0 at the bottom row.
  for (int y = 0; y < height; ++y) {
    const double t = height > 1 ? 1.0 - static_cast<double>(y) / (height - 1) : 1.0;
    FillRect(strip, legend_x, top + y, legend_x + kLegendBar, top + y + 1, ErrorColor(t));
  }
  Ring(strip, legend_x, top, kLegendBar, height, 1, kBlack, 0, 0, strip.width, strip.height);
  DrawText(strip, legend_x, o.gap + kLabelPad, "dE76", scale, kBlack);
  const int tx = legend_x + kLegendBar + 4, th = TextHeight(scale);
  DrawText(strip, tx, top, tick_max, scale, kBlack);
  DrawText(strip, tx, top + height - th, "0", scale, kBlack);
  if (height >= 3 * th) DrawText(strip, tx, top + (height - th) / 2, tick_mid, scale, kBlack);
  return strip;
}

}  // namespace fusedep
