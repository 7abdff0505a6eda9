// The planned start of a painted print (start_purge.h).
#include "paint/start_purge.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "util/error.h"

namespace fusedep {

namespace {

// The first layer's deposits: their extent in X and Y, and the first depositing move.
struct FirstLayer {
  double x_lo = 1e300, x_hi = -1e300, y_lo = 1e300, y_hi = -1e300;
  const ToolpathMove* first = nullptr;
};

FirstLayer MeasureFirstLayer(const Toolpath& path) {
  FirstLayer f;
  for (const ToolpathMove& m : path.moves) {
    if (!m.Extrudes()) continue;
    if (!f.first) f.first = &m;
    if (m.layer != f.first->layer) break;
    f.x_lo = std::min({f.x_lo, m.from[0], m.to[0]});
    f.x_hi = std::max({f.x_hi, m.from[0], m.to[0]});
    f.y_lo = std::min({f.y_lo, m.from[1], m.to[1]});
    f.y_hi = std::max({f.y_hi, m.from[1], m.to[1]});
  }
  return f;
}

std::string Mm(double v) { return fmt::format("{:.3f}", v); }

// The feature marker line in force at line `line` (the last one before it), or "".
std::string MarkerBefore(const Toolpath& path, std::int64_t line) {
  for (std::int64_t i = line - 1; i >= 0; --i) {
    const std::string_view l = path.Line(i);
    if (l.rfind(";TYPE:", 0) == 0 || l.rfind("; FEATURE:", 0) == 0) return std::string(l);
  }
  return "";
}

// The absolute E position before move `m` (M82 files): its E word less its E delta.
double EBefore(const Toolpath& path, const ToolpathMove& m) {
  const std::string_view l = path.Line(m.line);
  const std::string word(l.substr(m.e_begin, m.e_end - m.e_begin));
  return std::stod(word) - m.e;
}

// The purge rows' text: a lifted travel to the first row, the serpentine, a lifted travel back.
std::string PurgeText(const Toolpath& path, const StartPurge& p, const ToolpathMove& first,
                      double width, double height, double e_per_mm, const StartPurgeOptions& o) {
  const double z = first.from[2], lift = z + o.lift;
  const double step = p.rows > 1 ? (p.y1 - p.y0) / (p.rows - 1) : 0;
  std::string t = fmt::format(
      "; fusedep start purge: {:.1f} mm^3 in {} rows of {:.1f} mm ({:.2f} x {:.2f} mm bead): the "
      "hidden lead-in held {:.1f} of the {:.1f} mm^3 the nozzle needs (docs/paint.md)\n",
      p.added_volume, p.rows, p.x1 - p.x0, width, height, p.hidden_volume, p.needed_volume);
  t += ";TYPE:Skirt/Brim\n";
  if (!path.relative_e) t += "G92 E0\n";
  t += fmt::format("G0 Z{} F{}\nG0 X{} Y{}\nG0 Z{}\n", Mm(lift), Mm(o.travel_feed), Mm(p.x0),
                   Mm(p.y0), Mm(z));
  if (first.feed > 0) t += fmt::format("G1 F{}\n", Mm(first.feed));  // else: the feed in force
  double e_total = 0, length_left = p.added_volume / (width * height);
  for (int r = 0; r < p.rows && length_left > 0; ++r) {
    const double y = p.y0 + r * step;
    if (r > 0) {  // one bead width across to the next row, extruding
      const double x = r % 2 ? p.x1 : p.x0;
      e_total += e_per_mm * std::abs(step);
      t += fmt::format("G1 X{} Y{} E{:.5f}\n", Mm(x), Mm(y),
                       path.relative_e ? e_per_mm * std::abs(step) : e_total);
      length_left -= std::abs(step);
    }
    const double run = std::min(p.x1 - p.x0, std::max(length_left, 0.0));
    const double x = r % 2 ? p.x1 - run : p.x0 + run;
    e_total += e_per_mm * run;
    t += fmt::format("G1 X{} Y{} E{:.5f}\n", Mm(x), Mm(y),
                     path.relative_e ? e_per_mm * run : e_total);
    length_left -= run;
  }
  t += fmt::format("G0 Z{} F{}\nG0 X{} Y{}\nG0 Z{}\n", Mm(lift), Mm(o.travel_feed),
                   Mm(first.from[0]), Mm(first.from[1]), Mm(first.from[2]));
  if (!path.relative_e) t += fmt::format("G92 E{:.8g}\n", EBefore(path, first));
  if (first.feed > 0) t += fmt::format("G1 F{}\n", Mm(first.feed));  // else: the feed in force
  const std::string marker = MarkerBefore(path, first.line);
  if (!marker.empty()) t += marker + "\n";
  t += "; fusedep start purge end\n";
  return t;
}

}  // namespace

StartPurge PlanStartPurge(const Toolpath& path, const Visibility& visibility,
                          const VolumeNozzle& nozzle, const StartPurgeOptions& o) {
  StartPurge p;
  p.needed_volume = nozzle.dead_volume + std::log(1.0 / kStartPurgeResidual) * nozzle.mixing_volume;
  const double area = 0.25 * std::numbers::pi * o.filament_diameter * o.filament_diameter;
  bool seen = false;
  for (const ToolpathMove& m : path.moves) {
    if (!m.Extrudes()) continue;
    if (visibility[m.feature] > 0) {
      seen = true;
      break;
    }
    p.hidden_volume += m.deposit * area;
  }
  if (!o.enabled || !seen || p.hidden_volume >= p.needed_volume) return p;

  const FirstLayer f = MeasureFirstLayer(path);
  const ToolpathMove& first = *f.first;
  const double width = first.width > 0 ? first.width : o.line_width;
  const double height = first.height > 0 ? first.height : o.layer_height;
  p.added_volume = p.needed_volume - p.hidden_volume;
  const double row = std::max(f.x_hi - f.x_lo, kMinPurgeRow);
  p.x0 = 0.5 * (f.x_lo + f.x_hi) - 0.5 * row;
  // Rows of `row` mm joined by one-width steps: each row and its step lay (row + width) mm.
  const double length = p.added_volume / (width * height);
  p.rows = std::max(1, static_cast<int>(std::ceil(length / (row + width))));
  const double depth = (p.rows - 1) * width;
  const double bed_x = o.bed_size ? (*o.bed_size)[0] : 1e300;
  const double bed_y = o.bed_size ? (*o.bed_size)[1] : 1e300;
  // Centred on the first layer, shifted along x to stay on the bed (an object near its edge).
  p.x0 = std::max(p.x0, kPurgeMargin);
  p.x0 = std::min(p.x0, bed_x - kPurgeMargin - row);
  p.x1 = p.x0 + row;
  const bool x_fits = p.x0 >= kPurgeMargin && p.x1 <= bed_x - kPurgeMargin;
  if (x_fits && f.y_lo - kPurgeGap - depth >= kPurgeMargin) {
    p.y0 = f.y_lo - kPurgeGap;  // in front, towards the front edge
    p.y1 = p.y0 - depth;
  } else if (x_fits && f.y_hi + kPurgeGap + depth <= bed_y - kPurgeMargin) {
    p.y0 = f.y_hi + kPurgeGap;  // behind, towards the back edge
    p.y1 = p.y0 + depth;
  } else {
    throw Error(fmt::format(
        "the start purge ({:.1f} mm^3: {} rows of {:.1f} mm) fits neither in front of nor behind "
        "the first layer on the bed; move the object, or pass --no-start-purge (the first "
        "visible walls then show the nozzle's previous mix)",
        p.added_volume, p.rows, row));
  }
  p.before_line = first.line;
  const double e_per_mm = width * height / area;
  p.text = PurgeText(path, p, first, width, height, e_per_mm, o);
  return p;
}

std::string WithStartPurge(const Toolpath& path, const StartPurge& purge) {
  if (purge.before_line < 0) return path.text;
  const std::uint64_t at = path.line_start[static_cast<std::size_t>(purge.before_line)];
  std::string out;
  out.reserve(path.text.size() + purge.text.size());
  out.append(path.text, 0, at);
  out += purge.text;
  out.append(path.text, at, std::string::npos);
  return out;
}

}  // namespace fusedep
