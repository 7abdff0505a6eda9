// Learning curves as plain SVG line charts (no plotting library): stacked panels, each with
// its own axes, several labelled series, optional dashed reference lines.
#pragma once
#include <string>
#include <vector>

namespace fusedep::learn {

struct CurveSeries {
  std::string label;
  std::string color;         // any SVG colour
  std::vector<double> x, y;  // non-finite y values are gaps
  bool dashed = false;
};

struct CurvePanel {
  std::string title;
  std::string x_label;
  std::string y_label;
  std::vector<CurveSeries> series;
};

// An SVG document with the panels stacked vertically.
std::string CurveSvg(const std::vector<CurvePanel>& panels);

}  // namespace fusedep::learn
