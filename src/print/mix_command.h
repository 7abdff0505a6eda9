// The mix commands of a mixing printer, shared by every G-code writer (print's image layer, the
// sublayer strata and paint's painted slicer G-code): exact decimal rounding of a mix and the
// text that sets it in each flavour.
//
// Rounding. A mix (entries >= 0, any positive sum) is rounded to integer units of 10^-decimals
// that sum to exactly 10^decimals (largest-remainder method: floor every fraction, give the
// leftover units to the largest remainders, ties in channel order), so no fraction moves by more
// than one unit and RepRapFirmware, which does not normalise, keeps the flow right.
//
// Text (channel k = material k):
//   Marlin "g1":   " A.. B.. C.. D.. H.. I.." appended to a G1 (DIRECT_MIXING_IN_G1)
//   Marlin "m165": "M165 A.. B.." on its own line (DIRECT_MIXING_IN_G1)
//   Marlin "m163": "M163 S<k> P<f>" per channel, then "M164" (plain MIXING_EXTRUDER), or
//                  "M164 S<n>" when the printer names a virtual tool (marlin_vtool)
//   rrf:           "M567 P<tool> E<f1>:<f2>:.." (a mixing tool; ratios in drive order)
// Marlin's factors are fractions summing to 1, or with mix_units "percent" the same units
// written as percentages summing to 100 (the decimal point two places on: 0.2500 -> 25).
// Marlin mixing extruders have at most kMaxMarlinChannels channels (letters A B C D H I).
#pragma once
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "print/printer.h"

namespace fusedep {

inline constexpr int kMaxMarlinChannels = 6;
inline constexpr const char* kMarlinMixLetters = "ABCDHI";  // Marlin's mixing letters, in order

// 10^decimals, for decimals in [0, 18].
std::int64_t Pow10(int decimals);

// Appends units * 10^-decimals as the shortest exact decimal ("0.25", "1", "0", "-0.0003").
void AppendUnits(std::string& out, std::int64_t units, int decimals);
std::string FormatUnits(std::int64_t units, int decimals);

// Rounds `mix` as stated above into mix.size() values at `units`; `remainder` and `order` are
// scratch of that size (so that rounding a million moves allocates nothing).
void RoundMix(std::span<const double> mix, int decimals, std::int64_t* units, double* remainder,
              std::size_t* order);
std::vector<std::int64_t> RoundMix(const std::vector<double>& mix, int decimals);

// How a writer sends mixes: the flavour, Marlin's mixing mode, the RRF tool, the decimals.
struct MixDialect {
  GcodeFlavor flavor = GcodeFlavor::kMarlin;
  MarlinMixing marlin_mixing = MarlinMixing::kM165;
  int rrf_tool = 0;
  int decimals = 4;
  int vtool = -1;        // Marlin: M164 S<vtool>; -1: a bare M164
  bool percent = false;  // Marlin: factors as percentages
  // True when the mix travels on every G1 (Marlin "g1") instead of on lines of its own.
  bool OnMove() const {
    return flavor == GcodeFlavor::kMarlin && marlin_mixing == MarlinMixing::kG1;
  }
};
MixDialect MixDialectOf(const PrinterDescription& printer, GcodeFlavor flavor);

// Appends the mix as words: " A.. B.." (Marlin) or "f1:f2:.." (RepRapFirmware).
void AppendMixWords(std::string& out, const MixDialect& dialect,
                    std::span<const std::int64_t> units);
// Appends the line(s), each ending in '\n', that set the mix before a move; nothing in Marlin's
// "g1" mode (the words go on the move: AppendMixWords).
void AppendMixCommand(std::string& out, const MixDialect& dialect,
                      std::span<const std::int64_t> units);

}  // namespace fusedep
