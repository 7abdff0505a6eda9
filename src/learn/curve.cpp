// Plain SVG line charts for learning curves: nice ticks, polylines, a legend per panel.
#include "learn/curve.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "util/text.h"

namespace fusedep::learn {
namespace {

constexpr double kWidth = 720, kPanelHeight = 300;
constexpr double kLeft = 70, kRight = 20, kTop = 34, kBottom = 46;

// A tick step of 1, 2 or 5 times a power of ten giving about `count` ticks over [lo, hi].
double TickStep(double lo, double hi, int count) {
  const double raw = (hi - lo) / count;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * p >= raw) return m * p;
  return 10 * p;
}

std::string Number(double v) {
  const double a = std::fabs(v);
  if (a >= 1e6 || (a > 0 && a < 1e-3)) return fmt::format("{:.2g}", v);
  if (a >= 1000) return fmt::format("{:.0f}", v);
  return fmt::format("{:.4g}", v);
}

}  // namespace

std::string CurveSvg(const std::vector<CurvePanel>& panels) {
  const double height = kPanelHeight * static_cast<double>(std::max<std::size_t>(1, panels.size()));
  std::string svg = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{0}\" height=\"{1}\" "
      "viewBox=\"0 0 {0} {1}\" font-family=\"sans-serif\" font-size=\"12\">\n"
      "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
      kWidth, height);
  for (std::size_t p = 0; p < panels.size(); ++p) {
    const CurvePanel& panel = panels[p];
    const double y0 = kPanelHeight * static_cast<double>(p);
    double xmin = std::numeric_limits<double>::infinity(), xmax = -xmin;
    double ymin = xmin, ymax = -xmin;
    for (const auto& s : panel.series)
      for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
        xmin = std::min(xmin, s.x[i]);
        xmax = std::max(xmax, s.x[i]);
        ymin = std::min(ymin, s.y[i]);
        ymax = std::max(ymax, s.y[i]);
      }
    if (!std::isfinite(xmin)) xmin = 0, xmax = 1, ymin = 0, ymax = 1;
    if (xmax <= xmin) xmax = xmin + 1;
    if (ymax <= ymin) ymax = ymin + 1, ymin -= 1;
    const double pad = 0.05 * (ymax - ymin);
    ymin -= pad;
    ymax += pad;
    const double pw = kWidth - kLeft - kRight, ph = kPanelHeight - kTop - kBottom;
    auto sx = [&](double x) { return kLeft + (x - xmin) / (xmax - xmin) * pw; };
    auto sy = [&](double y) { return y0 + kTop + (ymax - y) / (ymax - ymin) * ph; };
    svg += fmt::format("<text x=\"{}\" y=\"{}\" font-size=\"14\">{}</text>\n", kLeft, y0 + 20,
                       XmlEscape(panel.title));
    svg += fmt::format(
        "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#444\"/>\n",
        kLeft, y0 + kTop, pw, ph);
    const double xs = TickStep(xmin, xmax, 6), ys = TickStep(ymin, ymax, 5);
    for (double t = std::ceil(xmin / xs) * xs; t <= xmax + 1e-9 * xs; t += xs)
      svg += fmt::format(
          "<line x1=\"{0:.1f}\" y1=\"{1:.1f}\" x2=\"{0:.1f}\" y2=\"{2:.1f}\" stroke=\"#ddd\"/>"
          "<text x=\"{0:.1f}\" y=\"{3:.1f}\" text-anchor=\"middle\">{4}</text>\n",
          sx(t), y0 + kTop, y0 + kTop + ph, y0 + kTop + ph + 16, Number(t));
    for (double t = std::ceil(ymin / ys) * ys; t <= ymax + 1e-9 * ys; t += ys)
      svg += fmt::format(
          "<line x1=\"{0:.1f}\" y1=\"{1:.1f}\" x2=\"{2:.1f}\" y2=\"{1:.1f}\" stroke=\"#ddd\"/>"
          "<text x=\"{3:.1f}\" y=\"{4:.1f}\" text-anchor=\"end\">{5}</text>\n",
          kLeft, sy(t), kLeft + pw, kLeft - 6, sy(t) + 4, Number(t));
    svg += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n", kLeft + pw / 2,
                       y0 + kPanelHeight - 8, XmlEscape(panel.x_label));
    svg += fmt::format(
        "<text transform=\"translate(16,{}) rotate(-90)\" text-anchor=\"middle\">{}</text>\n",
        y0 + kTop + ph / 2, XmlEscape(panel.y_label));
    for (std::size_t k = 0; k < panel.series.size(); ++k) {
      const CurveSeries& s = panel.series[k];
      std::string points;
      auto flush = [&] {
        if (!points.empty())
          svg += fmt::format(
              "<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\"{} points=\"{}\"/>\n",
              s.color, s.dashed ? " stroke-dasharray=\"6,4\"" : "", points);
        points.clear();
      };
      for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
          flush();
          continue;
        }
        points += fmt::format("{:.1f},{:.1f} ", sx(s.x[i]), sy(s.y[i]));
      }
      flush();
      const double ly = y0 + kTop + 14 + 16 * static_cast<double>(k);
      svg += fmt::format(
          "<line x1=\"{0}\" y1=\"{1}\" x2=\"{2}\" y2=\"{1}\" stroke=\"{3}\" stroke-width=\"2\"{4}/>"
          "<text x=\"{5}\" y=\"{6}\">{7}</text>\n",
          kLeft + pw - 170, ly, kLeft + pw - 150, s.color,
          s.dashed ? " stroke-dasharray=\"6,4\"" : "", kLeft + pw - 145, ly + 4,
          XmlEscape(s.label));
    }
  }
  svg += "</svg>\n";
  return svg;
}

}  // namespace fusedep::learn
