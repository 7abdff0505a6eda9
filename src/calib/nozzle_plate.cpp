// The nozzle test plate: geometry, G-code and layout file (see nozzle_plate.h).
#include "calib/nozzle_plate.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "calib/markers.h"
#include "util/error.h"
#include "util/files.h"
#include "util/json.h"

namespace fusedep {

namespace {

double Luminance(const Material& m) { return color::LinearToXyz(m.reflectance)[1]; }

// A serpentine of `rows` rows from (x_left, y_top) downwards, `pitch` apart, each `width` long,
// joined at the ends; it stops after `length` mm of path (the whole serpentine when <= 0).
std::vector<PlatePoint> Serpentine(double x_left, double y_top, double width, double pitch,
                                   int rows, double length) {
  std::vector<PlatePoint> path{{x_left, y_top}};
  double s = 0;
  auto go = [&](PlatePoint to) {
    const PlatePoint from = path.back();
    const double d = std::hypot(to.x - from.x, to.y - from.y);
    if (length > 0 && s + d >= length) {
      const double f = (length - s) / d;
      path.push_back({from.x + f * (to.x - from.x), from.y + f * (to.y - from.y)});
      s = length;
      return false;
    }
    path.push_back(to);
    s += d;
    return true;
  };
  for (int r = 0; r < rows; ++r) {
    const double y = y_top - r * pitch;
    if (!go({r % 2 == 0 ? x_left + width : x_left, y})) break;
    if (r + 1 < rows && !go({r % 2 == 0 ? x_left + width : x_left, y - pitch})) break;
  }
  return path;
}

// The black cells of a marker whose top-left corner is (x, y_top), cells of `cell` mm, as
// strokes of `beads` beads per cell row across each run of consecutive black cells.
PlateMarker Marker(const std::string& dictionary, int id, double x, double y_top, double cell,
                   double bead, int darkest, double z, std::vector<PlateStroke>& strokes) {
  int n = 0;
  const std::vector<bool> black = MarkerCells(dictionary, id, &n);
  PlateMarker m;
  m.id = id;
  const double side = n * cell;
  m.corners = {PlatePoint{x, y_top}, PlatePoint{x + side, y_top},
               PlatePoint{x + side, y_top - side}, PlatePoint{x, y_top - side}};
  const int beads = static_cast<int>(std::lround(cell / bead));
  bool forward = true;
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c < n; ++c)
      if (black[static_cast<std::size_t>(r * n + c)])
        m.cells.push_back(
            {x + c * cell, y_top - (r + 1) * cell, x + (c + 1) * cell, y_top - r * cell});
    for (int k = 0; k < beads; ++k) {
      const double y = y_top - r * cell - (k + 0.5) * bead;
      std::vector<std::pair<double, double>> runs;
      for (int c = 0; c < n;) {
        if (!black[static_cast<std::size_t>(r * n + c)]) {
          ++c;
          continue;
        }
        int e = c;
        while (e < n && black[static_cast<std::size_t>(r * n + e)]) ++e;
        runs.push_back({x + c * cell, x + e * cell});
        c = e;
      }
      if (!forward) std::reverse(runs.begin(), runs.end());
      for (auto [a, b] : runs) {
        if (!forward) std::swap(a, b);
        strokes.push_back({fmt::format("marker {}", id), z, {{a, y}, {b, y}}, {{0, darkest}}});
      }
      forward = !forward;
    }
  }
  return m;
}

void CheckPositive(double v, const char* what, double most) {
  if (!std::isfinite(v) || v <= 0 || v > most)
    throw Error(fmt::format("{} is {}; it must be > 0 and at most {}", what, v, most));
}

// The plate's size, estimated from its dimensions before any point is laid out (the markers'
// beads, a few metres at most, are left out): at most kMaxPlateBeadMm of bead and kMaxPlatePoints
// path points, the bounds a layout is read back with. A fine bead or a large lag volume makes
// every segment long (lag_volume / bead area mm of bead), which is what overflows. `bed` is what
// CheckFitsBed says of the plate's lower bound ("" when it fits): a plate too large in both ways
// is told both.
void CheckPlateSize(double bead_mm, double points, double lag_volume, double w, double h,
                    const std::string& bed) {
  if (bead_mm <= kMaxPlateBeadMm && points <= static_cast<double>(kMaxPlatePoints)) {
    if (!bed.empty()) throw Error(bed);
    return;
  }
  throw Error(fmt::format(
      "the test plate would hold {:.3g} m of bead in {:.3g} path points (at most {:g} m and {}){}: "
      "its segments are the lag volume {:g} mm^3 over the bead's {:g} x {:g} mm; use a wider "
      "--bead-width, a higher --layer-height or a smaller --lag-volume",
      bead_mm / 1000, points, kMaxPlateBeadMm / 1000, kMaxPlatePoints,
      bed.empty() ? "" : " and be larger than the bed", lag_volume, w, h));
}

// Moves every point of the layout by (dx, dy).
void Shift(PlateLayout& p, double dx, double dy) {
  p.x0 += dx, p.x1 += dx, p.y0 += dy, p.y1 += dy;
  for (PlateStroke& s : p.strokes)
    for (PlatePoint& q : s.path) q.x += dx, q.y += dy;
  for (PlateMarker& m : p.markers) {
    for (PlatePoint& q : m.corners) q.x += dx, q.y += dy;
    for (auto& c : m.cells) c[0] += dx, c[2] += dx, c[1] += dy, c[3] += dy;
  }
}

// Why a plate of width x depth mm does not fit the printer's bed, or "" when it does (or the
// printer has no bed size).
std::string BedProblem(const PrinterDescription& printer, double width, double depth) {
  if (!printer.bed_size) return "";
  const auto [bx, by] = *printer.bed_size;
  if (width <= bx && depth <= by) return "";
  return fmt::format(
      "the test plate is {:.1f} x {:.1f} mm, larger than the bed ({} x {} mm): use fewer "
      "pairs, a shorter --row-length or a smaller --lag-volume",
      width, depth, bx, by);
}

// Places the plate at the bed's centre (or the printer's origin) and checks it fits.
void Place(PlateLayout& p, const PrinterDescription& printer) {
  double lo_x = 1e300, lo_y = 1e300, hi_x = -1e300, hi_y = -1e300;
  for (const PlateStroke& s : p.strokes)
    for (const PlatePoint& q : s.path) {
      lo_x = std::min(lo_x, q.x), hi_x = std::max(hi_x, q.x);
      lo_y = std::min(lo_y, q.y), hi_y = std::max(hi_y, q.y);
    }
  const double m = p.bead_width;  // beads reach half a width past their centre lines
  lo_x -= m, lo_y -= m, hi_x += m, hi_y += m;
  if (printer.bed_size) {
    const auto [bx, by] = *printer.bed_size;
    Shift(p, (bx - (hi_x - lo_x)) / 2 - lo_x, (by - (hi_y - lo_y)) / 2 - lo_y);
    if (const std::string bed = BedProblem(printer, hi_x - lo_x, hi_y - lo_y); !bed.empty())
      throw Error(bed);
  } else {
    Shift(p, printer.origin[0] - lo_x, printer.origin[1] - lo_y);
  }
}

void AddLines(PlateLayout& p, const std::vector<std::pair<int, int>>& pairs, double x_left,
              double y_top, double row, double z) {
  const double w = p.bead_width, pitch = 2 * w;
  const double segment = p.lag_volume / p.BeadArea() + p.reference_length;
  const double length = 3 * segment;
  const int rows = static_cast<int>(std::ceil(length / (row + pitch)));
  const double lane = (rows - 1) * pitch + w + 4 * w;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const auto [a, b] = pairs[k];
    PlateLine line;
    line.a = a, line.b = b;
    line.stroke = static_cast<int>(p.strokes.size());
    line.length = length;
    line.step_ab = segment, line.step_ba = 2 * segment;
    const double r = p.reference_length;
    line.reference_a = {{segment - r, segment}, {length - r, length}};
    line.reference_b = {{2 * segment - r, 2 * segment}};
    p.strokes.push_back({fmt::format("line {}: {} -> {} -> {}", k + 1, p.materials[a],
                                     p.materials[b], p.materials[a]),
                         z,
                         Serpentine(x_left, y_top - w / 2 - k * lane, row, pitch, rows, length),
                         {{0, a}, {segment, b}, {2 * segment, a}}});
    p.lines.push_back(line);
  }
}

}  // namespace

double PlateStroke::Length() const {
  double s = 0;
  for (std::size_t i = 1; i < path.size(); ++i)
    s += std::hypot(path[i].x - path[i - 1].x, path[i].y - path[i - 1].y);
  return s;
}

PlatePoint PlateStroke::At(double s, PlatePoint* direction) const {
  for (std::size_t i = 1; i < path.size(); ++i) {
    const double dx = path[i].x - path[i - 1].x, dy = path[i].y - path[i - 1].y;
    const double d = std::hypot(dx, dy);
    if (d <= 0) continue;
    if (s <= d || i + 1 == path.size()) {
      const double f = std::clamp(s / d, 0.0, 1.0);
      if (direction) *direction = {dx / d, dy / d};
      return {path[i - 1].x + f * dx, path[i - 1].y + f * dy};
    }
    s -= d;
  }
  if (direction) *direction = {1, 0};
  return path.empty() ? PlatePoint{} : path.back();
}

std::vector<std::pair<int, int>> ParsePairs(const std::string& text, const Materials& materials) {
  std::vector<std::pair<int, int>> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    std::size_t end = text.find(',', start);
    if (end == std::string::npos) end = text.size();
    const std::string item = text.substr(start, end - start);
    const std::size_t colon = item.find(':');
    if (colon == std::string::npos)
      throw Error(fmt::format("pair '{}' is not A:B (two material names)", item));
    const int a = materials.IndexOf(item.substr(0, colon));
    const int b = materials.IndexOf(item.substr(colon + 1));
    if (a < 0 || b < 0)
      throw Error(fmt::format("pair '{}' names a material that is not in {} (materials: {})", item,
                              materials.source, fmt::join(materials.Names(), ", ")));
    if (a == b) throw Error(fmt::format("pair '{}' names one material twice", item));
    out.push_back({a, b});
    start = end + 1;
  }
  return out;
}

PlateLayout MakeNozzlePlate(const PrinterDescription& printer, const Materials& materials,
                            const PlateOptions& o) {
  if (materials.size() < 2) throw Error("a nozzle test plate needs at least two materials");
  PlateLayout p;
  p.materials = materials.Names();
  p.materials_file = materials.source;
  p.bead_width = o.bead_width > 0 ? o.bead_width : 2 * printer.line_width;
  p.layer_height = o.layer_height > 0 ? o.layer_height : 1.5 * printer.layer_height;
  p.lag_volume =
      o.lag_volume > 0 ? o.lag_volume : 1.25 * (o.guess.dead_volume + 6 * o.guess.mixing_volume);
  p.reference_length = o.reference_length;
  CheckPositive(p.bead_width, "the bead width (mm)", kMaxPlateBeadWidth);
  CheckPositive(p.layer_height, "the layer height (mm)", kMaxPlateLayerHeight);
  CheckPositive(p.lag_volume, "the lag volume (mm^3)", kMaxNozzleVolume);
  CheckPositive(o.row_length, "the row length (mm)", kMaxPlateRow);
  CheckPositive(o.reference_length, "the reference length (mm)", kMaxPlateReference);
  std::vector<std::pair<int, int>> pairs = o.pairs;
  if (pairs.empty())
    for (int i = 0; i + 1 < materials.size(); ++i) pairs.push_back({i, i + 1});
  for (int i = 0; i < materials.size(); ++i) {
    if (Luminance(materials.items[i]) > Luminance(materials.items[p.lightest])) p.lightest = i;
    if (Luminance(materials.items[i]) < Luminance(materials.items[p.darkest])) p.darkest = i;
  }
  const double w = p.bead_width, h = p.layer_height;
  p.marker_cell = 3 * w;  // three beads a cell
  int side = 0;
  MarkerCells(p.dictionary, 0, &side);
  const double cell = p.marker_cell, marker = side * cell, quiet = 2 * cell;
  const double segment = p.lag_volume / p.BeadArea() + p.reference_length;
  const double rows_d = std::ceil(3 * segment / (o.row_length + 2 * w));
  const double lanes = pairs.size() * ((rows_d - 1) * 2 * w + 5 * w) - 4 * w;
  const double width = 4 * quiet + 2 * marker + o.row_length;
  const double height = std::ceil(std::max(lanes + 2 * quiet, 2 * marker + 3 * quiet) / w) * w;
  // The purge strips lie in front of the plate: rows of the plate's width, touching.
  const double purge_length = p.lag_volume / p.BeadArea() + p.reference_length;
  const double purge_rows_d = std::ceil(purge_length / (width + w));
  // The base alone, beads' margins included, is a lower bound of the plate's size on the bed.
  CheckPlateSize(pairs.size() * 3 * segment + 2 * purge_length + height / w * (width + w),
                 pairs.size() * 2 * (rows_d + 1) + 4 * (purge_rows_d + 1) + 2 * (height / w + 1),
                 p.lag_volume, w, h, BedProblem(printer, width + 2 * w, height + w));
  const int purge_rows = static_cast<int>(purge_rows_d);
  const double purge_height = purge_rows * w, gap = 2 * w;
  p.x0 = 0, p.x1 = width, p.y0 = 2 * (purge_height + gap), p.y1 = p.y0 + height;
  p.strokes.push_back({"purge: " + p.materials[p.lightest],
                       h,
                       Serpentine(0, p.y0 - gap - w / 2, width, w, purge_rows, purge_length),
                       {{0, p.lightest}}});
  p.strokes.push_back(
      {"base layer",
       h,
       Serpentine(0, p.y1 - w / 2, width, w, static_cast<int>(std::lround(height / w)), 0),
       {{0, p.lightest}}});
  p.strokes.push_back(
      {"purge: " + p.materials[p.darkest],
       h,
       Serpentine(0, p.y0 - 2 * gap - purge_height - w / 2, width, w, purge_rows, purge_length),
       {{0, p.darkest}}});
  const int per_side = height >= 3 * marker + 4 * quiet ? 3 : 2;
  int id = 0;
  for (int s = 0; s < 2; ++s)
    for (int k = 0; k < per_side; ++k) {
      const double x = s == 0 ? quiet : width - quiet - marker;
      const double top = p.y1 - quiet - k * (height - 2 * quiet - marker) / (per_side - 1);
      p.markers.push_back(Marker(p.dictionary, id++, x, top, cell, w, p.darkest, 2 * h, p.strokes));
    }
  const double lanes_top = p.y1 - (height - lanes) / 2;
  AddLines(p, pairs, 2 * quiet + marker, lanes_top, o.row_length, 2 * h);
  Place(p, printer);
  return p;
}

}  // namespace fusedep
