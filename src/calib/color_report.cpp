#include "calib/color_report.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "color/kubelka_munk.h"
#include "eval/figures.h"
#include "util/error.h"

namespace fusedep {

namespace {

// A rounded-up axis end: 1, 2 or 5 times a power of ten.
double NiceCeil(double v) {
  if (!(v > 0)) return 1.0;
  const double p = std::pow(10.0, std::floor(std::log10(v)));
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * p >= v) return m * p;
  return 10 * p;
}

// The x axis is logarithmic from kXMin to the axis end: the fitted errors (tenths) and the
// start's (tens) both stay readable.
constexpr double kXMin = 0.1;

double AxisX(double v, double x_max, double w, double left) {
  const double t = std::log(std::clamp(v, kXMin, x_max) / kXMin) / std::log(x_max / kXMin);
  return left + w * t;
}

std::string Curve(std::vector<double> v, double x_max, double w, double h, double left, double top,
                  const char* color) {
  std::sort(v.begin(), v.end());
  std::string pts = fmt::format("{:.1f},{:.1f}", left, top + h);
  for (std::size_t i = 0; i < v.size(); ++i) {
    const double x = AxisX(v[i], x_max, w, left);
    const double y0 = top + h * (1.0 - static_cast<double>(i) / v.size());
    const double y1 = top + h * (1.0 - static_cast<double>(i + 1) / v.size());
    pts += fmt::format(" {:.1f},{:.1f} {:.1f},{:.1f}", x, y0, x, y1);
  }
  pts += fmt::format(" {:.1f},{:.1f}", left + w, top);
  return fmt::format("<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"2\" points=\"{}\"/>\n",
                     color, pts);
}

void Fill(Image& img, int x0, int y0, int w, int h, const color::Vec3<double>& lab) {
  const color::Vec3<double> srgb = color::LabToSrgb(lab);
  for (int y = y0; y < std::min(y0 + h, img.height); ++y)
    for (int x = x0; x < std::min(x0 + w, img.width); ++x)
      for (int c = 0; c < 3; ++c)
        img.rgb[3 * (static_cast<std::size_t>(y) * img.width + x) + c] =
            static_cast<std::uint8_t>(std::lround(std::clamp(srgb[c], 0.0, 1.0) * 255));
}

}  // namespace

std::string CrossValidationSvg(const CrossValidation& cv) {
  const double left = 60, top = 40, w = 480, h = 260;
  const double x_max = std::max(1.0, NiceCeil(std::max(cv.start.max, cv.fitted.max)));
  std::string s = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" "
      "font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" "
      "fill=\"white\"/>\n",
      left + w + 30, top + h + 60);
  s += fmt::format(
      "<text x=\"{}\" y=\"20\" font-size=\"14\">Held-out CIEDE2000, {}-fold cross-validation "
      "({} swatches)</text>\n",
      left, cv.folds, cv.fitted_de.size());
  for (double tick = kXMin; tick <= x_max * (1 + 1e-9);) {
    const double x = AxisX(tick, x_max, w, left);
    s += fmt::format(
        "<line x1=\"{0:.1f}\" y1=\"{1}\" x2=\"{0:.1f}\" y2=\"{2}\" stroke=\"#ddd\"/>\n"
        "<text x=\"{0:.1f}\" y=\"{3}\" text-anchor=\"middle\">{4:g}</text>\n",
        x, top, top + h, top + h + 16, tick);
    const double decade = std::pow(10.0, std::floor(std::log10(tick) + 1e-9));
    const double m = std::round(tick / decade);
    tick = (m == 1 ? 2 : m == 2 ? 5 : 10) * decade;
  }
  for (int k = 0; k <= 5; ++k) {
    const double y = top + h * (1 - k / 5.0);
    s += fmt::format(
        "<line x1=\"{0}\" y1=\"{1:.1f}\" x2=\"{2}\" y2=\"{1:.1f}\" stroke=\"#ddd\"/>\n"
        "<text x=\"{3}\" y=\"{4:.1f}\" text-anchor=\"end\">{5:g}</text>\n",
        left, y, left + w, left - 6, y + 4, k / 5.0);
  }
  s += fmt::format(
      "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">CIEDE2000 of the prediction from the "
      "measurement (log scale)</text>\n<text x=\"14\" y=\"{}\" transform=\"rotate(-90 14 {})\" "
      "text-anchor=\"middle\">fraction of swatches</text>\n",
      left + w / 2, top + h + 36, top + h / 2, top + h / 2);
  s += Curve(cv.start_de, x_max, w, h, left, top, "#c0392b");
  s += Curve(cv.fitted_de, x_max, w, h, left, top, "#2471a3");
  const struct {
    const char* label;
    double median;
    const char* color;
  } keys[] = {{"start (unfitted)", cv.start.median, "#c0392b"},
              {"fitted", cv.fitted.median, "#2471a3"}};
  for (int k = 0; k < 2; ++k) {
    const double x = AxisX(keys[k].median, x_max, w, left);
    s += fmt::format(
        "<line x1=\"{0:.1f}\" y1=\"{1}\" x2=\"{0:.1f}\" y2=\"{2}\" stroke=\"{3}\" "
        "stroke-dasharray=\"4 3\"/>\n<text x=\"{4}\" y=\"{5}\" fill=\"{3}\">{6}: median "
        "{7:.2f}</text>\n",
        x, top, top + h, keys[k].color, left + w - 170, top + h - 40 + 18 * k, keys[k].label,
        keys[k].median);
  }
  return s + "</svg>\n";
}

Image SwatchComparisonImage(const std::vector<Swatch>& swatches, const Materials& start,
                            const Materials& fitted, int tile, int columns) {
  if (swatches.empty() || tile < 12 || columns < 1) throw Error("nothing to draw");
  const KubelkaMunk km_start(start), km_fit(fitted);
  const int gap = 4, label = TextHeight(1) + 4;
  const int count = static_cast<int>(swatches.size());
  const int cols = std::min(columns, count), rows = (count + cols - 1) / cols;
  Image img;
  img.width = gap + cols * (tile + gap);
  img.height = gap + rows * (tile + label + gap) + label;
  CheckImageSize(img.width, img.height, "swatch comparison");
  img.rgb.assign(img.Pixels() * 3, 255);
  DrawText(img, gap, gap, "each tile: measured | fitted | start", 1, {60, 60, 60});
  for (int k = 0; k < count; ++k) {
    const Swatch& s = swatches[k];
    const int x0 = gap + (k % cols) * (tile + gap);
    const int y0 = label + gap + (k / cols) * (tile + label + gap);
    DrawText(img, x0, y0, std::to_string(s.row), 1, {60, 60, 60});
    const int band = tile / 3;
    Fill(img, x0, y0 + label, band, tile, s.lab);
    Fill(img, x0 + band, y0 + label, band, tile, km_fit.Lab(s.fractions.data()));
    Fill(img, x0 + 2 * band, y0 + label, tile - 2 * band, tile, km_start.Lab(s.fractions.data()));
  }
  return img;
}

}  // namespace fusedep
