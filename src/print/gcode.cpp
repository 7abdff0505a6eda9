// G-code writer for mixing printers: validation, move merging, exact mix rounding, output.
#include "print/gcode.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <memory>
#include <numeric>
#include <span>
#include <string_view>

#include "fusedep/version.h"
#include "print/mix_command.h"
#include "util/error.h"

namespace fusedep {

namespace {

constexpr int kEDecimals = 7;            // decimals of printed E (0.1 um of filament)
constexpr int kXyzDecimals = 3;          // decimals of printed X Y Z (1 um)
constexpr double kNegativeSlack = 1e-9;  // tolerated negative round-off, clamped to 0
constexpr double kSumSlack = 1e-6;       // tolerated deviation of a row sum from 1

// A straight run of the path: `count` steps from `first`, each one pitch in the bed direction
// (dx, dy) (a row of the serpentine; rows grow towards -y, so dy = -drow).
struct Run {
  std::int64_t first = 0;
  std::int64_t count = 0;
  int dx = 1, dy = 0;
};

// One straight printing move: `count` path steps from `first`, inside run `run`; its mix is row
// k of the plan's flat `units` array (moves x materials, one allocation for all moves).
struct Move {
  std::int64_t first = 0;
  std::int64_t count = 0;
  std::size_t run = 0;
};

struct MovePlan {
  std::vector<Run> runs;
  std::vector<Move> moves;
  std::vector<std::int64_t> units;  // per move, the mix in units of 10^-decimals (sum 10^decimals)
  std::size_t materials = 0;
  std::span<const std::int64_t> Mix(std::size_t k) const {
    return {units.data() + k * materials, materials};
  }
};

std::int64_t CoordUnits(double mm) {
  return std::llround(mm * static_cast<double>(Pow10(kXyzDecimals)));
}

std::string FormatCoord(double mm) { return FormatUnits(CoordUnits(mm), kXyzDecimals); }

// The material names: one per channel, printable, within the flavour's channel limit.
void ValidateNames(const std::vector<std::string>& names, GcodeFlavor flavor) {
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
}

// Consecutive pixels of the path must be 4-neighbours (each step is one straight pitch).
void ValidateNeighbours(const Path& path) {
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

void Validate(const Path& path, const Mixtures& commands, const std::vector<std::string>& names,
              GcodeFlavor flavor) {
  ValidateNames(names, flavor);
  const std::size_t n = names.size();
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
  ValidateNeighbours(path);
}

// The path cut into straight runs: a run starts at a step and takes the direction to the next
// pixel (a last lone pixel keeps the direction it came in, a one-pixel path goes +x), and goes
// on while the path keeps that direction.
std::vector<Run> PlanRuns(const Path& path) {
  std::vector<Run> runs;
  auto step_dir = [&path](std::int64_t t) {  // (dcol, drow) from step t - 1 to step t
    return std::pair{path.ColAt(t) - path.ColAt(t - 1), path.RowAt(t) - path.RowAt(t - 1)};
  };
  std::int64_t s = 0;
  while (s < path.steps()) {
    std::pair<int, int> dir{1, 0};
    if (s + 1 < path.steps())
      dir = step_dir(s + 1);
    else if (s > 0)
      dir = step_dir(s);
    std::int64_t e = s + 1;
    while (e < path.steps() && step_dir(e) == dir) ++e;
    runs.push_back(Run{s, e - s, dir.first, -dir.second});
    s = e;
  }
  return runs;
}

MovePlan PlanMoves(const PrinterDescription& printer, const Path& path, const Mixtures& commands) {
  const auto n = static_cast<std::size_t>(commands.materials);
  const double tol = printer.merge_tolerance;
  MovePlan plan;
  plan.materials = n;
  plan.runs = PlanRuns(path);
  std::vector<double> lo(n), hi(n), sum(n), remainder(n);
  std::vector<std::size_t> order(n);
  for (std::size_t r = 0; r < plan.runs.size(); ++r) {
    const std::int64_t run_end = plan.runs[r].first + plan.runs[r].count;
    std::int64_t s = plan.runs[r].first;
    while (s < run_end) {
      const auto first = commands.row(static_cast<std::size_t>(s));
      for (std::size_t i = 0; i < n; ++i) lo[i] = hi[i] = sum[i] = std::max(first[i], 0.0);
      std::int64_t e = s + 1;
      for (; e < run_end; ++e) {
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
      plan.moves.push_back(Move{s, e - s, r});
      plan.units.resize(plan.units.size() + n);
      // RoundMix normalises: the mean mix.
      RoundMix(sum, printer.mix_decimals, plan.units.data() + plan.units.size() - n,
               remainder.data(), order.data());
      s = e;
    }
  }
  return plan;
}

class Writer {
 public:
  Writer(const PrinterDescription& printer, const Path& path, GcodeFlavor flavor)
      : p_(printer), path_(path), flavor_(flavor), dialect_(MixDialectOf(printer, flavor)) {}

  double X(int col) const { return p_.origin[0] + col * p_.pixel_pitch; }
  double Y(int row) const { return p_.origin[1] + (path_.height() - 1 - row) * p_.pixel_pitch; }
  // The boundary of step t's footprint where run r enters it (side -1) or leaves it (side +1).
  double EdgeX(std::int64_t t, const Run& r, int side) const {
    return X(path_.ColAt(t)) + side * r.dx * 0.5 * p_.pixel_pitch;
  }
  double EdgeY(std::int64_t t, const Run& r, int side) const {
    return Y(path_.RowAt(t)) + side * r.dy * 0.5 * p_.pixel_pitch;
  }

  // The turn between runs: a straight move at print speed that extrudes nothing (no E word).
  void Turn(double x, double y) {
    out_ += "G1 X";
    AppendUnits(out_, CoordUnits(x), kXyzDecimals);
    out_ += " Y";
    AppendUnits(out_, CoordUnits(y), kXyzDecimals);
    out_ += '\n';
  }

  void Line(std::string_view s) {
    out_ += s;
    out_ += '\n';
  }

  void Block(const std::string& code) {
    if (code.empty()) return;
    out_ += code;
    if (code.back() != '\n') out_ += '\n';
  }

  // The mix as AppendMix writes it, as a string.
  std::string Mix(std::span<const std::int64_t> units) {
    std::string saved;
    saved.swap(out_);
    AppendMix(units);
    saved.swap(out_);
    return saved;
  }

  // Appends the mix: " A.. B.." (Marlin) or "f1:f2:.." (RepRapFirmware).
  void AppendMix(std::span<const std::int64_t> units) { AppendMixWords(out_, dialect_, units); }

  // The line(s) that set the mix before a move, for flavours that set it on its own line.
  void SetMix(std::span<const std::int64_t> units) { AppendMixCommand(out_, dialect_, units); }

  // One printing move: "G1 X.. Y.. E.." (and the mix, in mode g1).
  void Move(std::int64_t x_units, std::int64_t y_units, std::int64_t e_units,
            std::span<const std::int64_t> mix, bool with_mix) {
    out_ += "G1 X";
    AppendUnits(out_, x_units, kXyzDecimals);
    out_ += " Y";
    AppendUnits(out_, y_units, kXyzDecimals);
    out_ += " E";
    AppendUnits(out_, e_units, kEDecimals);
    if (with_mix) AppendMix(mix);
    out_ += '\n';
  }

  void AppendInt(std::int64_t v) {
    char buf[24];
    out_.append(buf, static_cast<std::size_t>(std::to_chars(buf, buf + sizeof buf, v).ptr - buf));
  }

  void Reserve(std::size_t bytes) { out_.reserve(bytes); }

  // Header comments naming the material of each channel, in the flavour's terms.
  void ChannelComments(const std::vector<std::string>& names) {
    if (flavor_ == GcodeFlavor::kMarlin) {
      const std::string commit =
          p_.marlin_vtool >= 0 ? fmt::format(" + M164 S{}", p_.marlin_vtool) : " + M164";
      Line(fmt::format(
          "; flavour: marlin (mixing extruder, mix via {}{}{})", MarlinMixingName(p_.marlin_mixing),
          p_.marlin_mixing == MarlinMixing::kM163 ? commit : ", needs DIRECT_MIXING_IN_G1",
          dialect_.percent ? ", factors in percent" : ""));
      for (std::size_t i = 0; i < names.size(); ++i)
        Line(fmt::format("; channel {} (mixing stepper {}): {}", kMarlinMixLetters[i], i + 1,
                         names[i]));
    } else {
      Line(
          fmt::format("; flavour: rrf (mixing tool T{}, M567 ratios in drive order)", p_.rrf_tool));
      for (std::size_t i = 0; i < names.size(); ++i)
        Line(fmt::format("; ratio {} (drive {} of tool {}): {}", i + 1, i + 1, p_.rrf_tool,
                         names[i]));
    }
  }

  // The printer's start code, then millimetres, absolute positions, relative extrusion (and the
  // mixing tool for RepRapFirmware).
  void StartBlock() {
    Line("; --- start_gcode ---");
    Block(p_.start_gcode.For(flavor_));
    Line("; --- image ---");
    Line("G21 ; millimetres");
    Line("G90 ; absolute positions");
    Line("M83 ; relative extrusion");
    if (flavor_ == GcodeFlavor::kRrf) Line(fmt::format("T{} ; the mixing tool", p_.rrf_tool));
  }

  // A travel lifted above the layer (travel_lift over origin z) to (x, y), down to z, and the
  // printing feed rate.
  void TravelTo(double x, double y, double z) {
    const std::string travel_f = FormatCoord(p_.travel_speed * 60.0);
    Line(fmt::format("G0 Z{} F{}", FormatCoord(p_.origin[2] + p_.travel_lift), travel_f));
    Line(fmt::format("G0 X{} Y{} F{}", FormatCoord(x), FormatCoord(y), travel_f));
    Line(fmt::format("G0 Z{} F{}", FormatCoord(z), travel_f));
    Line(fmt::format("G1 F{}", FormatCoord(p_.print_speed * 60.0)));
  }

  std::string& out() { return out_; }

 private:
  const PrinterDescription& p_;
  const Path& path_;
  GcodeFlavor flavor_;
  MixDialect dialect_;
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

// Every point a printing move or turn reaches: each run's entry and exit boundaries (a run is
// straight, so its moves lie between them).
void CheckRunsOnBed(const PrinterDescription& p, const Writer& w, const std::vector<Run>& runs) {
  for (std::size_t r = 0; r < runs.size(); ++r) {
    const Run& run = runs[r];
    const std::int64_t last = run.first + run.count - 1;
    CheckBed(p, w.EdgeX(run.first, run, -1), w.EdgeY(run.first, run, -1),
             r == 0 ? "start point" : "move end");
    CheckBed(p, w.EdgeX(last, run, 1), w.EdgeY(last, run, 1), "move end");
  }
}

}  // namespace

struct GcodeLayer::Impl {
  const PrinterDescription& printer;
  const Path& path;
  std::vector<std::string> names;
  GcodeFlavor flavor;
  MovePlan plan;
  std::vector<std::int64_t> e_units;  // printed E per move, in units of 10^-kEDecimals
  std::vector<double> per_material;   // filament per material, mm
  std::int64_t printed = 0;           // total printed E, units
};

GcodeLayer::GcodeLayer(const PrinterDescription& printer, const Path& path,
                       const Mixtures& commands, const std::vector<std::string>& material_names,
                       GcodeFlavor flavor) {
  Validate(path, commands, material_names, flavor);
  impl_ = std::make_unique<Impl>(
      Impl{printer, path, material_names, flavor, PlanMoves(printer, path, commands), {}, {}, 0});
  Impl& d = *impl_;
  const std::vector<Move>& moves = d.plan.moves;
  const std::size_t n = material_names.size();
  const double e_step = printer.FilamentPerStep();
  const double e_scale = static_cast<double>(Pow10(kEDecimals));
  const std::int64_t mix_total = Pow10(printer.mix_decimals);

  Writer w(printer, path, flavor);
  CheckRunsOnBed(printer, w, d.plan.runs);

  // Printed E per move: differences of the rounded running total (no drift over many moves).
  d.e_units.resize(moves.size());
  d.per_material.assign(n, 0.0);
  std::int64_t steps_done = 0;
  for (std::size_t k = 0; k < moves.size(); ++k) {
    steps_done += moves[k].count;
    const std::int64_t target = std::llround(static_cast<double>(steps_done) * e_step * e_scale);
    d.e_units[k] = target - d.printed;
    d.printed = target;
    const auto mix = d.plan.Mix(k);
    for (std::size_t i = 0; i < n; ++i)
      d.per_material[i] += static_cast<double>(d.e_units[k]) / e_scale *
                           static_cast<double>(mix[i]) / static_cast<double>(mix_total);
  }
}

GcodeLayer::~GcodeLayer() = default;
GcodeLayer::GcodeLayer(GcodeLayer&&) noexcept = default;
GcodeLayer& GcodeLayer::operator=(GcodeLayer&&) noexcept = default;

std::string GcodeLayer::Text() const {
  std::string out;
  Write([&out](std::string_view piece) { out += piece; });
  return out;
}

void GcodeLayer::Write(const TextSink& sink) const {
  const Impl& d = *impl_;
  const PrinterDescription& printer = d.printer;
  const Path& path = d.path;
  const GcodeFlavor flavor = d.flavor;
  const std::vector<std::string>& material_names = d.names;
  const std::vector<Move>& moves = d.plan.moves;
  const MovePlan& plan = d.plan;
  const std::vector<std::int64_t>& e_units = d.e_units;
  const std::vector<double>& per_material = d.per_material;
  const std::int64_t printed = d.printed;
  const std::size_t n = material_names.size();
  const double pitch = printer.pixel_pitch;
  const double length = static_cast<double>(path.steps()) * pitch;
  const double volume = length * printer.line_width * printer.layer_height;
  Writer w(printer, path, flavor);

  // Header.
  w.Line(fmt::format("; fusedep {}: one layer of a mixing-printer image", kVersion));
  if (!printer.name.empty()) w.Line("; printer: " + printer.name);
  w.ChannelComments(material_names);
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
  w.StartBlock();
  const std::vector<Run>& runs = plan.runs;
  w.TravelTo(w.EdgeX(0, runs[0], -1), w.EdgeY(0, runs[0], -1), printer.origin[2]);

  const bool mix_on_g1 =
      flavor == GcodeFlavor::kMarlin && printer.marlin_mixing == MarlinMixing::kG1;
  // Handed on in pieces of about 1 MiB, so that the layer (tens of MB) never sits in memory.
  constexpr std::size_t kPiece = std::size_t{1} << 20;
  w.Reserve(kPiece + 4096);
  std::span<const std::int64_t> last_mix;
  for (std::size_t k = 0; k < moves.size(); ++k) {
    const Move& m = moves[k];
    const Run& run = runs[m.run];
    if (k > 0 && m.first == run.first) w.Turn(w.EdgeX(m.first, run, -1), w.EdgeY(m.first, run, -1));
    const auto mix = plan.Mix(k);
    if (!mix_on_g1 && (k == 0 || !std::equal(mix.begin(), mix.end(), last_mix.begin())))
      w.SetMix(mix);
    last_mix = mix;
    const std::int64_t last = m.first + m.count - 1;
    w.Move(CoordUnits(w.EdgeX(last, run, 1)), CoordUnits(w.EdgeY(last, run, 1)), e_units[k], mix,
           mix_on_g1);
    if (w.out().size() >= kPiece) {
      sink(w.out());
      w.out().clear();
    }
  }

  w.Line("; --- end_gcode ---");
  w.Block(printer.end_gcode.For(flavor));
  sink(w.out());
}

std::string WriteGcode(const PrinterDescription& printer, const Path& path,
                       const Mixtures& commands, const std::vector<std::string>& material_names) {
  return WriteGcode(printer, path, commands, material_names, printer.flavor);
}

std::string WriteGcode(const PrinterDescription& printer, const Path& path,
                       const Mixtures& commands, const std::vector<std::string>& material_names,
                       GcodeFlavor flavor) {
  return GcodeLayer(printer, path, commands, material_names, flavor).Text();
}

namespace {

// The checks of WriteStrataGcode's inputs (gcode.h), with the errors it throws.
void ValidateStrata(const Path& path, const Mixtures& strata, std::span<const double> thickness,
                    const std::vector<std::string>& material_names, GcodeFlavor flavor,
                    int purge_steps) {
  ValidateNames(material_names, flavor);
  ValidateNeighbours(path);
  const std::size_t n = material_names.size();
  const std::size_t k_count = strata.rows();
  if (strata.materials != static_cast<int>(n) || k_count == 0)
    throw Error(fmt::format("G-code: {} strata of {} materials for {} material names", k_count,
                            strata.materials, n));
  for (std::size_t k = 0; k < k_count; ++k) {
    double sum = 0;
    for (double v : strata.row(k)) {
      if (!std::isfinite(v) || v < -kNegativeSlack)
        throw Error(
            fmt::format("G-code: stratum {} has a mix fraction {} (must be >= 0)", k + 1, v));
      sum += v;
    }
    if (std::abs(sum - 1.0) > kSumSlack)
      throw Error(fmt::format("G-code: stratum {} mix sums to {}, not 1", k + 1, sum));
  }
  const auto pixels = static_cast<std::size_t>(path.width()) * path.height();
  if (thickness.size() != pixels * k_count)
    throw Error(fmt::format("G-code: {} thickness values for {} px and {} strata", thickness.size(),
                            pixels, k_count));
  for (std::size_t p = 0; p < pixels; ++p) {
    double sum = 0;
    for (std::size_t k = 0; k < k_count; ++k) {
      const double v = thickness[p * k_count + k];
      if (!std::isfinite(v) || v < -kNegativeSlack)
        throw Error(
            fmt::format("G-code: pixel {} has a stratum thickness {} (must be >= 0)", p, v));
      sum += v;
    }
    if (std::abs(sum - 1.0) > kSumSlack)
      throw Error(
          fmt::format("G-code: the strata thicknesses of pixel {} sum to {}, not 1", p, sum));
  }
  if (purge_steps < 0) throw Error(fmt::format("G-code: purge length {} < 0", purge_steps));
}

// The strata's mixes as the G-code states them (negative round-off clamped, then rounded).
std::vector<std::vector<std::int64_t>> StrataMixes(const Mixtures& strata, int decimals) {
  const std::size_t k_count = strata.rows();
  std::vector<std::vector<std::int64_t>> mixes(k_count);
  for (std::size_t k = 0; k < k_count; ++k) {
    const auto row = strata.row(k);
    std::vector<double> mix(row.begin(), row.end());
    for (double& v : mix) v = std::max(v, 0.0);
    mixes[k] = RoundMix(mix, decimals);
  }
  return mixes;
}

// The comments that open a strata file: what is printed, where, and its totals.
void StrataHeader(const PrinterDescription& printer, const Path& path,
                  const std::vector<std::string>& material_names,
                  const std::vector<std::vector<std::int64_t>>& mixes, int purge_steps, Writer& w) {
  const std::size_t n = material_names.size();
  const std::size_t k_count = mixes.size();
  const double pitch = printer.pixel_pitch;
  const double height = printer.layer_height;
  const double length = static_cast<double>(path.steps()) * pitch;
  const double volume = length * printer.line_width * height;
  w.Line(fmt::format("; fusedep {}: one layer of a mixing-printer image in {} strata", kVersion,
                     k_count));
  if (!printer.name.empty()) w.Line("; printer: " + printer.name);
  w.ChannelComments(material_names);
  w.Line(fmt::format("; image: {} x {} px, {} path, {} steps per stratum", path.width(),
                     path.height(), path.name(), path.steps()));
  w.Line(fmt::format("; pixel pitch {} mm, line width {} mm, layer height {} mm, filament {} mm",
                     pitch, printer.line_width, height, printer.filament_diameter));
  w.Line(fmt::format("; origin (bottom-left pixel centre) X{} Y{} Z{}; image row 0 at the back",
                     FormatCoord(printer.origin[0]), FormatCoord(printer.origin[1]),
                     FormatCoord(printer.origin[2])));
  w.Line(
      "; sublayer (Song et al. 2019): one pass per stratum with one constant mix; each move's Z "
      "is the top of the strata printed so far at its pixel and its E lays down that stratum's "
      "thickness there (thickness x line width x pitch / filament area)");
  w.Line(fmt::format(
      "; totals: {} passes ({} mm each), volume {:.3f} mm^3, {} purge{} of {} steps, print time "
      "about {:.1f} s ({} x one pass)",
      k_count, FormatCoord(length), volume, k_count - 1, k_count == 2 ? "" : "s", purge_steps,
      static_cast<double>(k_count) * length / printer.print_speed, k_count));
  for (std::size_t k = 0; k < k_count; ++k) {
    std::string mix;
    for (std::size_t i = 0; i < n; ++i)
      mix += fmt::format("{}{} {}", i ? ", " : "", material_names[i],
                         FormatUnits(mixes[k][i], printer.mix_decimals));
    w.Line(fmt::format("; stratum {}: {}", k + 1, mix));
  }
}

}  // namespace

std::string WriteStrataGcode(const PrinterDescription& printer, const Path& path,
                             const Mixtures& strata, std::span<const double> thickness,
                             const std::vector<std::string>& material_names, GcodeFlavor flavor,
                             int purge_steps) {
  ValidateStrata(path, strata, thickness, material_names, flavor, purge_steps);
  const std::size_t k_count = strata.rows();
  const auto pixels = static_cast<std::size_t>(path.width()) * path.height();

  const double pitch = printer.pixel_pitch;
  const double height = printer.layer_height;
  const double z_bottom = printer.origin[2] - height;
  const double e_full = printer.FilamentPerStep();  // a bead of the full layer height
  const double e_scale = static_cast<double>(Pow10(kEDecimals));
  Writer w(printer, path, flavor);
  const std::vector<Run> runs = PlanRuns(path);
  CheckRunsOnBed(printer, w, runs);
  // Purge line before stratum k (k >= 1): along +x below the image, two line widths apart.
  auto purge_y = [&](std::size_t k) {
    return printer.origin[1] - 2.0 * static_cast<double>(k) * printer.line_width;
  };
  if (k_count > 1 && purge_steps > 0) {
    CheckBed(printer, printer.origin[0], purge_y(k_count - 1), "purge line");
    CheckBed(printer, printer.origin[0] + purge_steps * pitch, purge_y(k_count - 1), "purge line");
  }

  const std::vector<std::vector<std::int64_t>> mixes = StrataMixes(strata, printer.mix_decimals);
  const std::int64_t purge_e = std::llround(purge_steps * e_full * e_scale);

  StrataHeader(printer, path, material_names, mixes, purge_steps, w);
  w.StartBlock();

  const bool mix_on_g1 =
      flavor == GcodeFlavor::kMarlin && printer.marlin_mixing == MarlinMixing::kG1;
  std::vector<double> below(pixels, 0.0);  // fraction of the layer printed under each pixel
  for (std::size_t k = 0; k < k_count; ++k) {
    const std::string g1_mix = mix_on_g1 ? w.Mix(mixes[k]) : "";
    if (k > 0) {
      // The purge the stratified method needs between strata (the paper's first drawback).
      w.Line(fmt::format("; --- purge {}: flush the chamber to stratum {}'s mix ---", k, k + 1));
      w.TravelTo(printer.origin[0], purge_y(k), printer.origin[2]);
      if (!mix_on_g1) w.SetMix(mixes[k]);
      w.Line(fmt::format("G1 X{} Y{} E{}{}", FormatCoord(printer.origin[0] + purge_steps * pitch),
                         FormatCoord(purge_y(k)), FormatUnits(purge_e, kEDecimals), g1_mix));
    }
    w.Line(fmt::format("; --- stratum {} of {} ---", k + 1, k_count));
    // Z of step t's bead in this pass: the top of strata 1..k there.
    auto top = [&](std::int64_t t) {
      const auto p = static_cast<std::size_t>(path.PixelAt(t));
      return z_bottom +
             height * std::min(below[p] + std::max(thickness[p * k_count + k], 0.0), 1.0);
    };
    w.TravelTo(w.EdgeX(0, runs[0], -1), w.EdgeY(0, runs[0], -1), top(0));
    if (k == 0 && !mix_on_g1) w.SetMix(mixes[k]);
    std::int64_t z_now = CoordUnits(top(0));
    // Printed E per move: differences of the rounded running total of this pass.
    double total = 0;
    std::int64_t printed = 0;
    for (std::size_t r = 0; r < runs.size(); ++r) {
      const Run& run = runs[r];
      if (r > 0) w.Turn(w.EdgeX(run.first, run, -1), w.EdgeY(run.first, run, -1));
      for (std::int64_t t = run.first; t < run.first + run.count; ++t) {
        // The bead lies at one height over the whole footprint: Z changes at its entry edge (the
        // move repeats it, so every printing line states its height).
        const std::int64_t z = CoordUnits(top(t));
        if (z != z_now) w.Line("G1 Z" + FormatUnits(z, kXyzDecimals));
        z_now = z;
        const auto p = static_cast<std::size_t>(path.PixelAt(t));
        const double h = std::max(thickness[p * k_count + k], 0.0);
        below[p] += h;
        total += h * e_full;
        const std::int64_t target = std::llround(total * e_scale);
        w.Line(fmt::format("G1 X{} Y{} Z{} E{}{}", FormatCoord(w.EdgeX(t, run, 1)),
                           FormatCoord(w.EdgeY(t, run, 1)), FormatUnits(z, kXyzDecimals),
                           FormatUnits(target - printed, kEDecimals), g1_mix));
        printed = target;
      }
    }
  }
  w.Line("; --- end_gcode ---");
  w.Block(printer.end_gcode.For(flavor));
  return std::move(w.out());
}

}  // namespace fusedep
