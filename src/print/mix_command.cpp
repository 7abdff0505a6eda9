// Mix commands shared by the G-code writers: exact decimal rounding and per-flavour text.
#include "print/mix_command.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <numeric>

namespace fusedep {

std::int64_t Pow10(int decimals) {
  std::int64_t p = 1;
  for (int i = 0; i < decimals; ++i) p *= 10;
  return p;
}

// With std::to_chars into a stack buffer: this runs several times per move.
void AppendUnits(std::string& out, std::int64_t units, int decimals) {
  char buf[48];
  char* p = buf;
  char* const end = buf + sizeof buf;
  const std::int64_t scale = Pow10(decimals);
  std::uint64_t a = static_cast<std::uint64_t>(units);
  if (units < 0) {
    *p++ = '-';
    a = 0 - a;
  }
  p = std::to_chars(p, end, a / static_cast<std::uint64_t>(scale)).ptr;
  std::uint64_t frac = a % static_cast<std::uint64_t>(scale);
  if (frac != 0) {
    int digits = decimals;
    while (frac % 10 == 0) {
      frac /= 10;
      --digits;
    }
    *p++ = '.';
    char f[24];
    const int len = static_cast<int>(std::to_chars(f, f + sizeof f, frac).ptr - f);
    for (int i = len; i < digits; ++i) *p++ = '0';  // zero-padded to `digits`
    p = std::copy(f, f + len, p);
  }
  out.append(buf, static_cast<std::size_t>(p - buf));
}

std::string FormatUnits(std::int64_t units, int decimals) {
  std::string out;
  AppendUnits(out, units, decimals);
  return out;
}

void RoundMix(std::span<const double> mix, int decimals, std::int64_t* units, double* remainder,
              std::size_t* order) {
  const std::int64_t total = Pow10(decimals);
  const double sum = std::accumulate(mix.begin(), mix.end(), 0.0);
  const std::size_t n = mix.size();
  std::int64_t assigned = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double scaled = mix[i] / sum * static_cast<double>(total);
    units[i] = static_cast<std::int64_t>(std::floor(scaled));
    remainder[i] = scaled - static_cast<double>(units[i]);
    assigned += units[i];
  }
  // Indices by decreasing remainder, ties in index order (a stable insertion sort: the same
  // order as std::stable_sort with remainder[a] > remainder[b], for a handful of entries).
  for (std::size_t i = 0; i < n; ++i) {
    std::size_t j = i;
    while (j > 0 && remainder[order[j - 1]] < remainder[i]) {
      order[j] = order[j - 1];
      --j;
    }
    order[j] = i;
  }
  // Leftover units number fewer than the entries (floors lose < 1 each); a float excess of at
  // most one unit is taken back from the smallest remainder that has a unit to give.
  for (std::size_t k = 0; assigned < total; ++k, ++assigned) ++units[order[k % n]];
  for (std::size_t k = n; assigned > total && k-- > 0;) {
    if (units[order[k]] > 0) {
      --units[order[k]];
      --assigned;
    }
  }
}

std::vector<std::int64_t> RoundMix(const std::vector<double>& mix, int decimals) {
  std::vector<std::int64_t> units(mix.size());
  std::vector<double> remainder(mix.size());
  std::vector<std::size_t> order(mix.size());
  RoundMix(mix, decimals, units.data(), remainder.data(), order.data());
  return units;
}

MixDialect MixDialectOf(const PrinterDescription& printer, GcodeFlavor flavor) {
  return MixDialect{flavor,
                    printer.marlin_mixing,
                    printer.rrf_tool,
                    printer.mix_decimals,
                    printer.marlin_vtool,
                    printer.mix_units == MixUnits::kPercent};
}

namespace {

void AppendInt(std::string& out, std::int64_t v) {
  char buf[24];
  out.append(buf, static_cast<std::size_t>(std::to_chars(buf, buf + sizeof buf, v).ptr - buf));
}

}  // namespace

namespace {

// The decimals a factor is written with: percentages move the point two places (decimals >= 2).
int FactorDecimals(const MixDialect& d) {
  return d.flavor == GcodeFlavor::kMarlin && d.percent ? d.decimals - 2 : d.decimals;
}

}  // namespace

void AppendMixWords(std::string& out, const MixDialect& dialect,
                    std::span<const std::int64_t> units) {
  const int decimals = FactorDecimals(dialect);
  for (std::size_t i = 0; i < units.size(); ++i) {
    if (dialect.flavor == GcodeFlavor::kRrf) {
      if (i) out += ':';
    } else {
      out += ' ';
      out += kMarlinMixLetters[i];
    }
    AppendUnits(out, units[i], decimals);
  }
}

void AppendMixCommand(std::string& out, const MixDialect& dialect,
                      std::span<const std::int64_t> units) {
  if (dialect.flavor == GcodeFlavor::kRrf) {
    out += "M567 P";
    AppendInt(out, dialect.rrf_tool);
    out += " E";
    AppendMixWords(out, dialect, units);
    out += '\n';
  } else if (dialect.marlin_mixing == MarlinMixing::kM165) {
    out += "M165";
    AppendMixWords(out, dialect, units);
    out += '\n';
  } else if (dialect.marlin_mixing == MarlinMixing::kM163) {
    for (std::size_t i = 0; i < units.size(); ++i) {
      out += "M163 S";
      AppendInt(out, static_cast<std::int64_t>(i));
      out += " P";
      AppendUnits(out, units[i], FactorDecimals(dialect));
      out += '\n';
    }
    out += "M164";
    if (dialect.vtool >= 0) {
      out += " S";
      AppendInt(out, dialect.vtool);
    }
    out += '\n';
  }
}

}  // namespace fusedep
