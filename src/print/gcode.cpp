// G-code writer for mixing printers: validation, move merging, exact mix rounding, output.
#include "print/gcode.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <string_view>

#include "fusedep/version.h"
#include "util/error.h"

namespace fusedep {

namespace {

constexpr int kMaxMarlinChannels = 6;
constexpr const char* kMarlinLetters = "ABCDHI";  // Marlin's mixing parameter letters, in order
constexpr int kEDecimals = 7;                     // decimals of printed E (0.1 um of filament)
constexpr int kXyzDecimals = 3;                   // decimals of printed X Y Z (1 um)
constexpr double kNegativeSlack = 1e-9;           // tolerated negative round-off, clamped to 0
constexpr double kSumSlack = 1e-6;                // tolerated deviation of a row sum from 1

// One straight printing move: `count` path steps from `first`, carrying one mix.
struct Move {
  std::int64_t first = 0;
  std::int64_t count = 0;
  std::vector<std::int64_t> mix_units;  // mix in units of 10^-decimals, summing to 10^decimals
};

std::int64_t Pow10(int decimals) {
  std::int64_t p = 1;
  for (int i = 0; i < decimals; ++i) p *= 10;
  return p;
}

// `units` * 10^-decimals as the shortest exact decimal ("0.25", "1", "0", "-0.0003").
std::string FormatUnits(std::int64_t units, int decimals) {
  const std::int64_t scale = Pow10(decimals);
  const bool negative = units < 0;
  const std::int64_t a = negative ? -units : units;
  std::string out = fmt::format("{}{}", negative ? "-" : "", a / scale);
  std::int64_t frac = a % scale;
  if (frac == 0) return out;
  int digits = decimals;
  while (frac % 10 == 0) {
    frac /= 10;
    --digits;
  }
  return fmt::format("{}.{:0{}}", out, frac, digits);
}

std::string FormatCoord(double mm) {
  return FormatUnits(std::llround(mm * static_cast<double>(Pow10(kXyzDecimals))), kXyzDecimals);
}

// Rounds a mixture (entries >= 0, any positive sum) to integer units of 10^-decimals that sum to
// exactly 10^decimals (largest-remainder method); each entry moves by less than one unit.
std::vector<std::int64_t> RoundMix(const std::vector<double>& mix, int decimals) {
  const std::int64_t total = Pow10(decimals);
  const double sum = std::accumulate(mix.begin(), mix.end(), 0.0);
  std::vector<std::int64_t> units(mix.size());
  std::vector<double> remainder(mix.size());
  std::int64_t assigned = 0;
  for (std::size_t i = 0; i < mix.size(); ++i) {
    const double scaled = mix[i] / sum * static_cast<double>(total);
    units[i] = static_cast<std::int64_t>(std::floor(scaled));
    remainder[i] = scaled - static_cast<double>(units[i]);
    assigned += units[i];
  }
  std::vector<std::size_t> order(mix.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return remainder[a] > remainder[b]; });
  // Leftover units number fewer than the entries (floors lose < 1 each); a float excess of at
  // most one unit is taken back from the smallest remainder that has a unit to give.
  for (std::size_t k = 0; assigned < total; ++k, ++assigned) ++units[order[k % order.size()]];
  for (std::size_t k = order.size(); assigned > total && k-- > 0;) {
    if (units[order[k]] > 0) {
      --units[order[k]];
      --assigned;
    }
  }
  return units;
}

void Validate(const Path& path, const Mixtures& commands, const std::vector<std::string>& names,
              GcodeFlavor flavor) {
  const std::size_t n = names.size();
  if (n == 0) throw Error("G-code: no material names given (one per feed-rate column)");
  for (std::size_t i = 0; i < n; ++i) {
    if (names[i].empty()) throw Error(fmt::format("G-code: material {} has an empty name", i + 1));
    if (names[i].find_first_of("\r\n") != std::string::npos)
      throw Error(fmt::format("G-code: material {} name has a line break", i + 1));
  }
  if (flavor == GcodeFlavor::kMarlin && n > kMaxMarlinChannels)
    throw Error(fmt::format(
        "G-code: {} materials, but a Marlin mixing extruder has at most {} channels (A B C D H "
        "I); use the rrf flavour or fewer materials",
        n, kMaxMarlinChannels));
  if (commands.materials != static_cast<int>(n))
    throw Error(
        fmt::format("G-code: feed-rate commands have {} columns but {} material names "
                    "were given",
                    commands.materials, n));
  if (commands.w.size() % n != 0)
    throw Error(
        fmt::format("G-code: feed-rate commands hold {} values, not a multiple of {} "
                    "materials",
                    commands.w.size(), n));
  const auto steps = static_cast<std::size_t>(path.steps());
  if (commands.rows() != steps)
    throw Error(
        fmt::format("G-code: feed-rate commands have {} rows but the {}x{} path has {} "
                    "steps",
                    commands.rows(), path.width(), path.height(), steps));
  for (std::size_t t = 0; t < steps; ++t) {
    const auto row = commands.row(t);
    double sum = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const double v = row[i];
      if (!std::isfinite(v) || v < -kNegativeSlack)
        throw Error(
            fmt::format("G-code: feed-rate command at step {} (row {}, col {}) has {} for "
                        "material '{}' (each must be finite and >= 0)",
                        t, path.RowAt(static_cast<std::int64_t>(t)),
                        path.ColAt(static_cast<std::int64_t>(t)), v, names[i]));
      sum += v;
    }
    if (std::abs(sum - 1.0) > kSumSlack)
      throw Error(
          fmt::format("G-code: feed-rate command at step {} (row {}, col {}) sums to {}, "
                      "not 1 (off the simplex)",
                      t, path.RowAt(static_cast<std::int64_t>(t)),
                      path.ColAt(static_cast<std::int64_t>(t)), sum));
  }
  for (std::int64_t t = 1; t < path.steps(); ++t) {
    const int jump =
        std::abs(path.RowAt(t) - path.RowAt(t - 1)) + std::abs(path.ColAt(t) - path.ColAt(t - 1));
    if (jump != 1)
      throw Error(
          fmt::format("G-code: the {} path jumps between steps {} and {}; the writer "
                      "needs consecutive pixels to be neighbours",
                      path.name(), t - 1, t));
  }
}

// Direction (dcol, drow) of the move that ends at step t.
std::pair<int, int> Direction(const Path& path, std::int64_t t) {
  if (path.steps() < 2) return {1, 0};
  if (t == 0) t = 1;
  return {path.ColAt(t) - path.ColAt(t - 1), path.RowAt(t) - path.RowAt(t - 1)};
}

std::vector<Move> PlanMoves(const PrinterDescription& printer, const Path& path,
                            const Mixtures& commands) {
  const auto n = static_cast<std::size_t>(commands.materials);
  const double tol = printer.merge_tolerance;
  std::vector<Move> moves;
  std::vector<double> lo(n), hi(n), sum(n);
  std::int64_t s = 0;
  while (s < path.steps()) {
    const auto first = commands.row(static_cast<std::size_t>(s));
    for (std::size_t i = 0; i < n; ++i) lo[i] = hi[i] = sum[i] = std::max(first[i], 0.0);
    const auto dir = Direction(path, s);
    std::int64_t e = s + 1;
    for (; e < path.steps() && Direction(path, e) == dir; ++e) {
      const auto row = commands.row(static_cast<std::size_t>(e));
      bool fits = true;
      for (std::size_t i = 0; i < n && fits; ++i) {
        const double v = std::max(row[i], 0.0);
        fits = std::max(hi[i], v) - std::min(lo[i], v) <= tol;
      }
      if (!fits) break;
      for (std::size_t i = 0; i < n; ++i) {
        const double v = std::max(row[i], 0.0);
        lo[i] = std::min(lo[i], v);
        hi[i] = std::max(hi[i], v);
        sum[i] += v;
      }
    }
    Move m;
    m.first = s;
    m.count = e - s;
    m.mix_units = RoundMix(sum, printer.mix_decimals);  // RoundMix normalises: the mean mix
    moves.push_back(std::move(m));
    s = e;
  }
  return moves;
}

class Writer {
 public:
  Writer(const PrinterDescription& printer, const Path& path, GcodeFlavor flavor)
      : p_(printer), path_(path), flavor_(flavor) {}

  double X(int col) const { return p_.origin[0] + col * p_.pixel_pitch; }
  double Y(int row) const { return p_.origin[1] + (path_.height() - 1 - row) * p_.pixel_pitch; }

  void Line(std::string_view s) {
    out_ += s;
    out_ += '\n';
  }

  void Block(const std::string& code) {
    if (code.empty()) return;
    out_ += code;
    if (code.back() != '\n') out_ += '\n';
  }

  std::string Mix(const std::vector<std::int64_t>& units) const {
    std::string s;
    for (std::size_t i = 0; i < units.size(); ++i) {
      if (flavor_ == GcodeFlavor::kRrf) {
        s += (i ? ":" : "") + FormatUnits(units[i], p_.mix_decimals);
      } else {
        s += fmt::format(" {}{}", kMarlinLetters[i], FormatUnits(units[i], p_.mix_decimals));
      }
    }
    return s;
  }

  // The line(s) that set the mix before a move, for flavours that set it on its own line.
  void SetMix(const std::vector<std::int64_t>& units) {
    if (flavor_ == GcodeFlavor::kRrf) {
      Line(fmt::format("M567 P{} E{}", p_.rrf_tool, Mix(units)));
    } else if (p_.marlin_mixing == MarlinMixing::kM165) {
      Line("M165" + Mix(units));
    } else if (p_.marlin_mixing == MarlinMixing::kM163) {
      for (std::size_t i = 0; i < units.size(); ++i)
        Line(fmt::format("M163 S{} P{}", i, FormatUnits(units[i], p_.mix_decimals)));
      Line("M164");
    }
  }

  std::string& out() { return out_; }

 private:
  const PrinterDescription& p_;
  const Path& path_;
  GcodeFlavor flavor_;
  std::string out_;
};

void CheckBed(const PrinterDescription& p, double x, double y, const char* what) {
  if (!p.bed_size) return;
  const auto& bed = *p.bed_size;
  if (x < 0 || y < 0 || x > bed[0] || y > bed[1])
    throw Error(
        fmt::format("G-code: the {} at X{:.3f} Y{:.3f} lies outside the printer's "
                    "bed_size {} x {} mm; move the origin or print smaller",
                    what, x, y, bed[0], bed[1]));
}

}  // namespace

std::string WriteGcode(const PrinterDescription& printer, const Path& path,
                       const Mixtures& commands, const std::vector<std::string>& material_names) {
  return WriteGcode(printer, path, commands, material_names, printer.flavor);
}

std::string WriteGcode(const PrinterDescription& printer, const Path& path,
                       const Mixtures& commands, const std::vector<std::string>& material_names,
                       GcodeFlavor flavor) {
  Validate(path, commands, material_names, flavor);
  const std::vector<Move> moves = PlanMoves(printer, path, commands);
  const std::size_t n = material_names.size();
  const double pitch = printer.pixel_pitch;
  const double e_step = printer.FilamentPerStep();
  const double e_scale = static_cast<double>(Pow10(kEDecimals));
  const std::int64_t mix_total = Pow10(printer.mix_decimals);

  Writer w(printer, path, flavor);
  const auto [dx, dy_row] = Direction(path, 0);
  const double start_x = w.X(path.ColAt(0)) - dx * pitch;
  const double start_y = w.Y(path.RowAt(0)) + dy_row * pitch;  // rows grow towards -y
  CheckBed(printer, start_x, start_y, "start point");
  for (const Move& m : moves) {
    const std::int64_t last = m.first + m.count - 1;
    CheckBed(printer, w.X(path.ColAt(last)), w.Y(path.RowAt(last)), "move end");
  }

  // Printed E per move: differences of the rounded running total (no drift over many moves).
  std::vector<std::int64_t> e_units(moves.size());
  std::vector<double> per_material(n, 0.0);
  std::int64_t printed = 0, steps_done = 0;
  for (std::size_t k = 0; k < moves.size(); ++k) {
    steps_done += moves[k].count;
    const std::int64_t target = std::llround(static_cast<double>(steps_done) * e_step * e_scale);
    e_units[k] = target - printed;
    printed = target;
    for (std::size_t i = 0; i < n; ++i)
      per_material[i] += static_cast<double>(e_units[k]) / e_scale *
                         static_cast<double>(moves[k].mix_units[i]) /
                         static_cast<double>(mix_total);
  }
  const double length = static_cast<double>(path.steps()) * pitch;
  const double volume = length * printer.line_width * printer.layer_height;

  // Header.
  w.Line(fmt::format("; fusedep {}: one layer of a mixing-printer image", kVersion));
  if (!printer.name.empty()) w.Line("; printer: " + printer.name);
  if (flavor == GcodeFlavor::kMarlin) {
    w.Line(fmt::format(
        "; flavour: marlin (mixing extruder, mix via {}{})",
        MarlinMixingName(printer.marlin_mixing),
        printer.marlin_mixing == MarlinMixing::kM163 ? " + M164" : ", needs DIRECT_MIXING_IN_G1"));
    for (std::size_t i = 0; i < n; ++i)
      w.Line(fmt::format("; channel {} (mixing stepper {}): {}", kMarlinLetters[i], i + 1,
                         material_names[i]));
  } else {
    w.Line(fmt::format("; flavour: rrf (mixing tool T{}, M567 ratios in drive order)",
                       printer.rrf_tool));
    for (std::size_t i = 0; i < n; ++i)
      w.Line(fmt::format("; ratio {} (drive {} of tool {}): {}", i + 1, i + 1, printer.rrf_tool,
                         material_names[i]));
  }
  w.Line(fmt::format("; image: {} x {} px, {} path, {} steps", path.width(), path.height(),
                     path.name(), path.steps()));
  w.Line(fmt::format("; pixel pitch {} mm, line width {} mm, layer height {} mm, filament {} mm",
                     pitch, printer.line_width, printer.layer_height, printer.filament_diameter));
  w.Line(fmt::format("; origin (bottom-left pixel centre) X{} Y{} Z{}; image row 0 at the back",
                     FormatCoord(printer.origin[0]), FormatCoord(printer.origin[1]),
                     FormatCoord(printer.origin[2])));
  w.Line(fmt::format("; merge tolerance {}, mix fractions to {} decimals summing to 1",
                     printer.merge_tolerance, printer.mix_decimals));
  w.Line(
      fmt::format("; totals: {} printing moves, path {:.3f} mm, volume {:.3f} mm^3, "
                  "filament {} mm, print time about {:.1f} s",
                  moves.size(), length, volume, FormatUnits(printed, kEDecimals),
                  length / printer.print_speed));
  for (std::size_t i = 0; i < n; ++i)
    w.Line(fmt::format("; filament {}: {:.4f} mm", material_names[i], per_material[i]));

  // Start code, modes, travel to the start point.
  w.Line("; --- start_gcode ---");
  w.Block(printer.start_gcode.For(flavor));
  w.Line("; --- image ---");
  w.Line("G21 ; millimetres");
  w.Line("G90 ; absolute positions");
  w.Line("M83 ; relative extrusion");
  if (flavor == GcodeFlavor::kRrf) w.Line(fmt::format("T{} ; the mixing tool", printer.rrf_tool));
  const std::string travel_f = FormatCoord(printer.travel_speed * 60.0);
  w.Line(fmt::format("G0 Z{} F{}", FormatCoord(printer.origin[2] + printer.travel_lift), travel_f));
  w.Line(fmt::format("G0 X{} Y{} F{}", FormatCoord(start_x), FormatCoord(start_y), travel_f));
  w.Line(fmt::format("G0 Z{} F{}", FormatCoord(printer.origin[2]), travel_f));
  w.Line(fmt::format("G1 F{}", FormatCoord(printer.print_speed * 60.0)));

  const bool mix_on_g1 =
      flavor == GcodeFlavor::kMarlin && printer.marlin_mixing == MarlinMixing::kG1;
  const std::vector<std::int64_t>* last_mix = nullptr;
  for (std::size_t k = 0; k < moves.size(); ++k) {
    const Move& m = moves[k];
    if (!mix_on_g1 && (!last_mix || *last_mix != m.mix_units)) w.SetMix(m.mix_units);
    last_mix = &m.mix_units;
    const std::int64_t last = m.first + m.count - 1;
    std::string line =
        fmt::format("G1 X{} Y{} E{}", FormatCoord(w.X(path.ColAt(last))),
                    FormatCoord(w.Y(path.RowAt(last))), FormatUnits(e_units[k], kEDecimals));
    if (mix_on_g1) line += w.Mix(m.mix_units);
    w.Line(line);
  }

  w.Line("; --- end_gcode ---");
  w.Block(printer.end_gcode.For(flavor));
  return std::move(w.out());
}

}  // namespace fusedep
