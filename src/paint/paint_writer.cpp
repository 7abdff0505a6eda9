// The painted G-code writer: mix runs, move splits, exact E (paint_writer.h).
#include "paint/paint_writer.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "util/error.h"

namespace fusedep {

namespace {

constexpr int kMinEDecimals = 5;
constexpr int kXyzDecimals = 3;

// Runs of steps under the merge tolerance, with their rounded mean mixes.
struct MixRuns {
  std::vector<std::int64_t> first;  // first step of each run, then T
  std::vector<std::int64_t> units;  // runs x materials
  std::size_t n = 0;
  std::span<const std::int64_t> Mix(std::size_t r) const { return {units.data() + r * n, n}; }
};

void ValidateCommands(const Mixtures& u, std::size_t steps, const PaintWriterOptions& o) {
  const std::size_t n = o.material_names.size();
  if (n == 0) throw Error("paint: no material names");
  if (o.dialect.flavor == GcodeFlavor::kMarlin && n > kMaxMarlinChannels)
    throw Error(fmt::format(
        "paint: {} materials, but a Marlin mixing extruder has at most {} channels; use rrf", n,
        kMaxMarlinChannels));
  if (!(o.merge_tolerance >= 0 && o.merge_tolerance < 1))
    throw Error(fmt::format("paint: merge tolerance {} not in [0, 1)", o.merge_tolerance));
  if (u.materials != static_cast<int>(n) || u.rows() != steps)
    throw Error(fmt::format("paint: {} x {} commands for {} steps of {} materials", u.rows(),
                            u.materials, steps, n));
  for (std::size_t t = 0; t < steps; ++t) {
    double sum = 0;
    for (double v : u.row(t)) {
      if (!std::isfinite(v) || v < -1e-9)
        throw Error(fmt::format("paint: command of step {} has {} (must be finite, >= 0)", t, v));
      sum += v;
    }
    if (std::abs(sum - 1) > 1e-6)
      throw Error(fmt::format("paint: command of step {} sums to {}, not 1", t, sum));
  }
}

MixRuns PlanRuns(const Mixtures& u, double tol, int decimals) {
  MixRuns runs;
  const auto n = static_cast<std::size_t>(u.materials);
  runs.n = n;
  std::vector<double> lo(n), hi(n), sum(n), rem(n);
  std::vector<std::size_t> order(n);
  std::vector<std::int64_t> mix(n);
  const std::size_t steps = u.rows();
  std::size_t s = 0;
  while (s < steps) {
    for (std::size_t i = 0; i < n; ++i) lo[i] = hi[i] = sum[i] = std::max(u.row(s)[i], 0.0);
    std::size_t e = s + 1;
    for (; e < steps; ++e) {
      bool fits = true;
      for (std::size_t i = 0; i < n && fits; ++i) {
        const double v = std::max(u.row(e)[i], 0.0);
        fits = std::max(hi[i], v) - std::min(lo[i], v) <= tol;
      }
      if (!fits) break;
      for (std::size_t i = 0; i < n; ++i) {
        const double v = std::max(u.row(e)[i], 0.0);
        lo[i] = std::min(lo[i], v);
        hi[i] = std::max(hi[i], v);
        sum[i] += v;
      }
    }
    RoundMix(sum, decimals, mix.data(), rem.data(), order.data());
    const bool same = !runs.first.empty() &&
                      std::equal(mix.begin(), mix.end(), runs.units.end() - static_cast<long>(n));
    if (!same) {
      runs.first.push_back(static_cast<std::int64_t>(s));
      runs.units.insert(runs.units.end(), mix.begin(), mix.end());
    }
    s = e;
  }
  runs.first.push_back(static_cast<std::int64_t>(steps));
  return runs;
}

// An exact decimal ("-1.25", ".5", "+3") in units of 10^-decimals (decimals >= its digits).
std::int64_t DecimalUnits(std::string_view s, int decimals) {
  bool neg = false;
  if (!s.empty() && (s[0] == '-' || s[0] == '+')) {
    neg = s[0] == '-';
    s.remove_prefix(1);
  }
  std::int64_t v = 0;
  int frac = -1;
  for (char c : s) {
    if (c == '.') {
      frac = 0;
      continue;
    }
    if (frac >= 0) ++frac;
    v = v * 10 + (c - '0');
  }
  for (int k = std::max(frac, 0); k < decimals; ++k) v *= 10;
  return neg ? -v : v;
}

void AppendCoord(std::string& out, char axis, double mm) {
  out += ' ';
  out += axis;
  AppendUnits(out, std::llround(mm * 1000.0), kXyzDecimals);
}

// Writes one extruding move `m` (line text `line`) that deposits [a, b) in runs from `run`.
class MoveSplitter {
 public:
  MoveSplitter(const MixRuns& runs, double dv, const PaintWriterOptions& o, std::string& out,
               PaintWriteStats& stats)
      : runs_(runs), dv_(dv), o_(o), out_(out), stats_(stats) {}

  void Write(const ToolpathMove& m, std::string_view line, double a, double b) {
    while (RunEnd(run_) <= a + 1e-9 * dv_ && run_ + 1 < runs_.first.size() - 1) ++run_;
    // The pieces: (end fraction of E, run), split where a run ends inside (a, b).
    pieces_.clear();
    const double repaid = m.e > 0 ? (m.e - m.deposit) / m.e : 0.0;
    std::size_t r = run_;
    while (r + 1 < runs_.first.size() - 1 && RunEnd(r) < b - 1e-9 * dv_) {
      pieces_.push_back({repaid + (1 - repaid) * (RunEnd(r) - a) / (b - a), r});
      ++r;
    }
    pieces_.push_back({1.0, r});
    run_ = r;
    // Pieces after one that ends at the move's end (at the printed precision) are part of it.
    while (pieces_.size() > 1 && SamePoint(m, pieces_[pieces_.size() - 2].f, 1.0)) {
      pieces_.pop_back();
      pieces_.back().f = 1.0;
    }
    const int d = std::max<int>(m.e_decimals, kMinEDecimals);
    const std::size_t eb = m.e_begin, ee = m.e_end;
    const std::int64_t word = DecimalUnits(line.substr(eb, ee - eb), d);
    const std::int64_t total = m.relative_e ? word : std::llround(m.e * std::pow(10.0, d));
    const std::int64_t start = m.relative_e ? 0 : word - total;
    std::int64_t done = 0;
    double prev_f = 0;
    bool first = true;
    for (std::size_t p = 0; p < pieces_.size(); ++p) {
      const bool last = p + 1 == pieces_.size();
      const std::int64_t upto =
          last ? total : std::llround(pieces_[p].f * static_cast<double>(total));
      // A piece that prints no E, or ends where the last one ends at the printed precision, is
      // merged into the next piece.
      if (!last && (upto == done || SamePoint(m, pieces_[p].f, prev_f))) continue;
      const auto mix = runs_.Mix(pieces_[p].run);
      const bool change = !have_mix_ || !std::equal(mix.begin(), mix.end(), mix_.begin());
      if (change) {
        AppendMixCommand(out_, o_.dialect, mix);
        mix_.assign(mix.begin(), mix.end());
        have_mix_ = true;
        ++stats_.mix_changes;
      }
      if (last) {
        WriteLast(line, eb, ee, m.relative_e ? total - done : word, d, change);
      } else {
        WritePiece(m, line, pieces_[p].f, m.relative_e ? upto - done : start + upto, d, first,
                   change);
        if (first) ++stats_.moves_split;
        ++stats_.moves_added;
      }
      const double share = static_cast<double>(upto - done) / static_cast<double>(total);
      for (std::size_t i = 0; i < mix.size(); ++i)
        stats_.filament_mm[i] += m.deposit * share * static_cast<double>(mix[i]) /
                                 static_cast<double>(Pow10(o_.dialect.decimals));
      done = upto;
      prev_f = pieces_[p].f;
      first = false;
    }
  }

 private:
  struct Piece {
    double f;
    std::size_t run;
  };
  // Whether the points at fractions f and g of the move print the same (3 decimals).
  static bool SamePoint(const ToolpathMove& m, double f, double g) {
    for (int i = 0; i < 3; ++i)
      if (std::llround((m.from[i] + f * (m.to[i] - m.from[i])) * 1000.0) !=
          std::llround((m.from[i] + g * (m.to[i] - m.from[i])) * 1000.0))
        return false;
    return true;
  }
  double RunEnd(std::size_t r) const { return static_cast<double>(runs_.first[r + 1]) * dv_; }

  void WritePiece(const ToolpathMove& m, std::string_view line, double f, std::int64_t e, int d,
                  bool first, bool change) {
    out_ += "G1";
    if (first && m.f_end > m.f_begin) {  // the move's F word, its number as written
      out_ += " F";
      out_ += line.substr(m.f_begin, m.f_end - m.f_begin);
    }
    if (m.MovesXy()) {
      AppendCoord(out_, 'X', m.from[0] + f * (m.to[0] - m.from[0]));
      AppendCoord(out_, 'Y', m.from[1] + f * (m.to[1] - m.from[1]));
    }
    if (m.from[2] != m.to[2]) AppendCoord(out_, 'Z', m.from[2] + f * (m.to[2] - m.from[2]));
    out_ += " E";
    AppendUnits(out_, e, d);
    if (change && o_.dialect.OnMove()) AppendMixWords(out_, o_.dialect, mix_);
    out_ += '\n';
  }

  void WriteLast(std::string_view line, std::size_t eb, std::size_t ee, std::int64_t e, int d,
                 bool change) {
    std::string text(line.substr(0, eb));
    AppendUnits(text, e, d);
    text += line.substr(ee);
    if (change && o_.dialect.OnMove()) {
      std::size_t cmd_end = std::min(text.find(';'), text.size());
      while (cmd_end > 0 && (text[cmd_end - 1] == ' ' || text[cmd_end - 1] == '\t')) --cmd_end;
      std::string words;
      AppendMixWords(words, o_.dialect, mix_);
      text.insert(cmd_end, words);
    }
    out_ += text;
    out_ += '\n';
  }

  const MixRuns& runs_;
  double dv_;
  const PaintWriterOptions& o_;
  std::string& out_;
  PaintWriteStats& stats_;
  std::size_t run_ = 0;
  std::vector<Piece> pieces_;
  std::vector<std::int64_t> mix_;
  bool have_mix_ = false;
};

// E with the fewest decimals (at most kMaxEDecimals) that give `e` to 1e-9 mm.
std::string ExactE(double e) {
  for (int d = kMinEDecimals; d < kMaxEDecimals; ++d) {
    const double scaled = e * std::pow(10.0, d);
    if (std::abs(scaled - std::round(scaled)) < 1e-9 * std::pow(10.0, d)) {
      std::string s;
      AppendUnits(s, std::llround(scaled), d);
      return s;
    }
  }
  std::string s;
  AppendUnits(s, std::llround(e * std::pow(10.0, kMaxEDecimals)), kMaxEDecimals);
  return s;
}

// The text of a tool line when one extruder prints every tool (paint_writer.h).
void WriteToolLine(const ToolLine& t, std::string_view line, std::string& out,
                   PaintWriteStats& stats) {
  if (t.kind == ToolLine::kTemperature && t.tool == t.active) {
    std::size_t begin = t.word_begin;
    if (begin > 0 && (line[begin - 1] == ' ' || line[begin - 1] == '\t')) --begin;
    out += line.substr(0, begin);
    out += line.substr(t.word_end);
    out += '\n';
    ++stats.tool_lines;
    return;
  }
  out += kRemovedPrefix;
  out += line;
  out += '\n';
  ++(t.kind == ToolLine::kChange ? stats.tool_changes : stats.tool_lines);
  if (t.kind != ToolLine::kChange || std::abs(t.balance) < 1e-9) return;
  if (t.relative_e) {
    out += "G1 E" + ExactE(t.balance) + kBalanceComment + "\n";
  } else {
    out += "G92 E" + ExactE(t.e_position - t.balance) + kBalanceComment + "\n";
    out += "G1 E" + ExactE(t.e_position) + kBalanceComment + "\n";
  }
}

bool HoldsCommand(std::string_view line) {
  for (char c : line) {
    if (c == ';') return false;
    if (c != ' ' && c != '\t' && c != '\r') return true;
  }
  return false;
}

}  // namespace

Mixtures WrittenMixes(const Mixtures& commands, double merge_tolerance, int decimals) {
  const MixRuns runs = PlanRuns(commands, merge_tolerance, decimals);
  Mixtures out(commands.rows(), commands.materials);
  const double scale = static_cast<double>(Pow10(decimals));
  for (std::size_t r = 0; r + 1 < runs.first.size(); ++r) {
    const auto mix = runs.Mix(r);
    for (auto t = static_cast<std::size_t>(runs.first[r]);
         t < static_cast<std::size_t>(runs.first[r + 1]); ++t)
      for (std::size_t i = 0; i < mix.size(); ++i)
        out.row(t)[i] = static_cast<double>(mix[i]) / scale;
  }
  return out;
}

std::string WritePaintedGcode(const Toolpath& path, const std::vector<double>& cumulative,
                              double step_volume, const Mixtures& commands,
                              const PaintWriterOptions& options, PaintWriteStats* stats_out,
                              const FractionFn& progress) {
  const auto steps =
      static_cast<std::size_t>(std::max(1.0, std::ceil(cumulative.back() / step_volume)));
  ValidateCommands(commands, steps, options);
  if (cumulative.size() != path.moves.size() + 1)
    throw Error("paint: the cumulative volumes do not match the moves");
  const MixRuns runs = PlanRuns(commands, options.merge_tolerance, options.dialect.decimals);
  PaintWriteStats stats;
  stats.filament_mm.assign(options.material_names.size(), 0.0);
  std::string out;
  out.reserve(path.text.size() + path.text.size() / 4 + options.header.size());
  MoveSplitter splitter(runs, step_volume, options, out, stats);
  std::size_t k = 0, tl = 0;
  bool header_done = false;
  for (std::int64_t i = 0; i < path.lines(); ++i) {
    const std::string_view line = path.Line(i);
    if (!header_done && HoldsCommand(line)) {
      out += options.header;
      header_done = true;
    }
    while (k < path.moves.size() && path.moves[k].line < i) ++k;
    while (tl < path.tool_lines.size() && path.tool_lines[tl].line < i) ++tl;
    if (options.one_extruder && tl < path.tool_lines.size() && path.tool_lines[tl].line == i) {
      WriteToolLine(path.tool_lines[tl], line, out, stats);
    } else if (k < path.moves.size() && path.moves[k].line == i &&
               cumulative[k + 1] > cumulative[k]) {
      splitter.Write(path.moves[k], line, cumulative[k], cumulative[k + 1]);
    } else {
      out += line;
      out += '\n';
    }
    if (progress && i > 0 && (i & 0xffff) == 0)
      progress(static_cast<double>(i) / static_cast<double>(path.lines()));
  }
  if (progress) progress(1.0);
  if (!header_done) out += options.header;
  if (stats_out) *stats_out = stats;
  return out;
}

}  // namespace fusedep
