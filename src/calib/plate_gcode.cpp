// The nozzle test plate's G-code: each stroke after a lifted travel, split where its commanded
// material changes, the mix sent in the printer's dialect (print/mix_command.h).
#include <fmt/format.h>

#include <cmath>
#include <string>

#include "calib/nozzle_plate.h"
#include "util/error.h"

namespace fusedep {

namespace {

// A number with at most `decimals` decimals, trailing zeros dropped ("12.5", "3", "-0.25").
std::string Num(double v, int decimals) {
  std::string s = fmt::format("{:.{}f}", v, decimals);
  if (s.find('.') != std::string::npos) {
    while (s.back() == '0') s.pop_back();
    if (s.back() == '.') s.pop_back();
  }
  if (s == "-0") s = "0";
  return s;
}

class PlateWriter {
 public:
  PlateWriter(const PlateLayout& l, const PrinterDescription& p, GcodeFlavor flavor)
      : l_(l), p_(p), dialect_(MixDialectOf(p, flavor)) {
    e_per_mm_ = l.BeadArea() / p.FilamentArea();
  }

  std::string Write() {
    Header();
    out_ += "; --- start_gcode ---\n";
    Block(p_.start_gcode.For(dialect_.flavor));
    out_ +=
        "; --- plate ---\nG21 ; millimetres\nG90 ; absolute positions\nM83 ; relative extrusion\n";
    if (dialect_.flavor == GcodeFlavor::kRrf)
      out_ += fmt::format("T{} ; the mixing tool\n", dialect_.rrf_tool);
    for (const PlateStroke& s : l_.strokes) Stroke(s);
    out_ += "; --- end_gcode ---\n";
    Block(p_.end_gcode.For(dialect_.flavor));
    return std::move(out_);
  }

 private:
  void Header() {
    out_ += "; fusedep nozzle test plate (fusedep calibrate plate; layout in layout.json)\n";
    out_ += fmt::format("; bead {} mm wide, {} mm high ({} mm^3 per mm); lag volume {} mm^3\n",
                        Num(l_.bead_width, 4), Num(l_.layer_height, 4), Num(l_.BeadArea(), 5),
                        Num(l_.lag_volume, 3));
    for (std::size_t i = 0; i < l_.materials.size(); ++i)
      out_ += dialect_.flavor == GcodeFlavor::kMarlin
                  ? fmt::format("; channel {}: {}\n", kMarlinMixLetters[i], l_.materials[i])
                  : fmt::format("; ratio {} (drive {} of tool {}): {}\n", i + 1, i + 1,
                                dialect_.rrf_tool, l_.materials[i]);
    for (std::size_t k = 0; k < l_.lines.size(); ++k) {
      const PlateLine& line = l_.lines[k];
      out_ += fmt::format("; line {}: {} to {} at {} mm, back at {} mm of {} mm\n", k + 1,
                          l_.materials[line.a], l_.materials[line.b], Num(line.step_ab, 3),
                          Num(line.step_ba, 3), Num(line.length, 3));
    }
  }

  void Block(const std::string& code) {
    if (code.empty()) return;
    out_ += code;
    if (code.back() != '\n') out_ += '\n';
  }

  void SetMix(int material) {
    units_.assign(l_.materials.size(), 0);
    units_[static_cast<std::size_t>(material)] = Pow10(dialect_.decimals);
    if (!dialect_.OnMove()) AppendMixCommand(out_, dialect_, units_);
  }

  void Move(PlatePoint to, double length) {
    e_total_ += length * e_per_mm_;
    const double printed = std::round(e_total_ * 1e5) / 1e5;
    out_ += fmt::format("G1 X{} Y{} E{}", Num(to.x, 3), Num(to.y, 3), Num(printed - e_printed_, 5));
    e_printed_ = printed;
    if (dialect_.OnMove()) AppendMixWords(out_, dialect_, units_);
    out_ += '\n';
  }

  void Stroke(const PlateStroke& s) {
    out_ += fmt::format("; --- {} ---\n", s.section);
    const std::string travel = Num(p_.travel_speed * 60, 1);
    out_ += fmt::format("G0 Z{} F{}\n", Num(s.z + p_.travel_lift, 3), travel);
    out_ += fmt::format("G0 X{} Y{}\n", Num(s.path[0].x, 3), Num(s.path[0].y, 3));
    out_ += fmt::format("G0 Z{}\n", Num(s.z, 3));
    out_ += fmt::format("G1 F{}\n", Num(p_.print_speed * 60, 1));
    std::size_t next_mix = 0;
    double at = 0;  // path position of the last point written
    for (std::size_t i = 1; i < s.path.size(); ++i) {
      const PlatePoint a = s.path[i - 1], b = s.path[i];
      const double d = std::hypot(b.x - a.x, b.y - a.y), start = at;
      while (true) {
        if (next_mix < s.mixes.size() && s.mixes[next_mix].at <= at + 1e-9) {
          SetMix(s.mixes[next_mix].material);
          ++next_mix;
          continue;
        }
        const double stop =
            next_mix < s.mixes.size() ? std::min(s.mixes[next_mix].at, start + d) : start + d;
        const double f = d > 0 ? (stop - start) / d : 1;
        if (stop > at + 1e-9) Move({a.x + f * (b.x - a.x), a.y + f * (b.y - a.y)}, stop - at);
        at = stop;
        if (stop >= start + d - 1e-9) break;
      }
      at = start + d;
    }
  }

  const PlateLayout& l_;
  const PrinterDescription& p_;
  MixDialect dialect_;
  double e_per_mm_ = 0, e_total_ = 0, e_printed_ = 0;
  std::vector<std::int64_t> units_;
  std::string out_;
};

}  // namespace

std::string WritePlateGcode(const PlateLayout& layout, const PrinterDescription& printer,
                            GcodeFlavor flavor) {
  if (flavor == GcodeFlavor::kMarlin &&
      layout.materials.size() > static_cast<std::size_t>(kMaxMarlinChannels))
    throw Error(fmt::format("Marlin mixes at most {} materials; the plate has {}",
                            kMaxMarlinChannels, layout.materials.size()));
  return PlateWriter(layout, printer, flavor).Write();
}

}  // namespace fusedep
