// Reading a mixing hotend's G-code the way its firmware runs it: which mix of the inputs is in
// force at every line. The inverse of mix_command.h, for files fusedep wrote and for files from
// anyone else (a slicer's mixing script, a hand edit). Channel k is material k throughout.
//
// Marlin (MIXING_EXTRUDER; Marlin's mixer keeps a collector and virtual tools):
//   M163 S<k> P<w>   sets channel k of the collector to w (w >= 0, any scale; k < channels)
//   M164 [S<t>]      commits the collector, normalised (w / sum w), to virtual tool t (default:
//                    the active one); the collector keeps its values
//   M165 A.. B.. ..  sets the collector from the letters A B C D H I (absent ones 0) and commits
//                    it to the active virtual tool; with none of the letters it does nothing
//   G0/G1 A.. ..     the same on a move (DIRECT_MIXING_IN_G1), in force for that move
//   T<t>             selects virtual tool t, 0 <= t < kMarlinVirtualTools
//   At boot the collector is 0 and virtual tools 0 .. channels-1 are the pure inputs (tool k:
//   channel k only), which is what a multi-material slice's T0..Tn select; a T selecting any other
//   tool before an M164 S<t> defined it is an error. M166 S1 (a gradient mix) is refused: the
//   gradient is not modelled.
// RepRapFirmware:
//   M563 P<t> D<d0:d1:..>   defines tool t with extruder drives d (drive k = material k); its mix
//                           is 1 for the first drive and 0 for the others until an M567 (RRF's
//                           default); D-1 deletes the tool
//   M567 P<t> E<r0:r1:..>   sets tool t's mix ratios, one per drive of the tool (RRF refuses
//                           another count). RRF does not normalise: each drive extrudes E x r, so
//                           the colour is r / sum r and the flow is E x sum r (Flow())
//   T<t>                    selects tool t; T-1 deselects (extruding then is an error)
//   Tool `rrf_tool` is taken as defined by config.g (drives 0 .. channels-1 in material order) and
//   selected before the file starts; its ratios are unknown until an M567 sets them. Any other
//   tool must be defined by an M563 in the file before an M567 or a T names it.
// Before the first command that sets or selects the mix in force, no mix is in force (HasMix is
// false): the hotend then holds whatever the nozzle model assumes before the print.
// Lines are read as the firmware reads them: a ';' comment, a leading N<line number> and a
// trailing *<checksum> are dropped; letters are case-insensitive; RRF strings ("..") are skipped.
// Bad input is an Error starting "G-code line N: ": a number that is not finite, a negative
// factor, a channel or drive out of range, a mix of all zeros, a tool never defined, a wrong count
// of RRF ratios, or a command of the other firmware's dialect.
#pragma once
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "print/printer.h"

namespace fusedep {

inline constexpr int kMarlinVirtualTools = 16;  // Marlin's default MIXING_VIRTUAL_TOOLS
inline constexpr int kMaxRrfTools = 1000;       // tool numbers this reader accepts: 0..999

struct MixReaderOptions {
  int channels = 0;  // the materials, in channel (drive) order
  GcodeFlavor flavor = GcodeFlavor::kMarlin;
  int rrf_tool = 0;  // RepRapFirmware: the mixing tool config.g defines and selects
};

// The kinds of mix command a file holds (bits of MixInterpreter::seen()).
enum MixCommandKind : unsigned {
  kMixM163 = 1u << 0,
  kMixM164 = 1u << 1,
  kMixM165 = 1u << 2,
  kMixG1 = 1u << 3,  // mixing factors on a G0/G1
  kMixT = 1u << 4,   // a tool selection
  kMixM563 = 1u << 5,
  kMixM567 = 1u << 6,
};
// "M163, M164, T" for the bits set.
std::string MixCommandNames(unsigned kinds);

// The firmware that a file's mix commands are written for: RRF when it holds an M563 or M567,
// else Marlin when it holds an M163, M164, M165 or a G0/G1 with mixing factors A B C or D; none
// when it holds none of these (T-codes alone say nothing of the firmware).
std::optional<GcodeFlavor> DetectMixFlavor(std::string_view text);

class MixInterpreter {
 public:
  // Throws Error for channels outside [1, 6] (Marlin) or [1, 64] (RRF), or an rrf_tool outside
  // [0, kMaxRrfTools).
  explicit MixInterpreter(const MixReaderOptions& options);
  // One line without its line break; `line` is its 1-based number, for errors.
  void Feed(std::string_view text, std::int64_t line);
  // Whether a mix is in force, and which: fractions in channel order that sum to 1.
  bool HasMix() const { return has_mix_; }
  const std::vector<double>& Mix() const { return mix_; }
  // Extruded material per unit of E: the sum of the RRF ratios in force, 1 for Marlin.
  double Flow() const { return flow_; }
  // Counts the changes of the mix in force (or of its flow); a caller compares it to see one.
  std::int64_t revision() const { return revision_; }
  // Throws Error naming `line` when an extruding move there has no tool (RRF after T-1).
  void CheckExtrusion(std::int64_t line) const;
  // The kinds of mix command met (MixCommandKind bits), and the lines holding one.
  unsigned seen() const { return seen_; }
  std::int64_t mix_lines() const { return mix_lines_; }
  // How many different tools the T-codes selected.
  int tools_selected() const;

 private:
  struct Tool {
    bool defined = false;
    bool has_mix = false;
    std::vector<int> drives;     // RRF: the tool's drives, in the order of its ratios
    std::vector<double> ratios;  // RRF: as given (Marlin: the normalised mix)
  };
  struct Word {
    char letter;
    std::string_view value;
  };
  void Marlin(char letter, int code, std::int64_t line);  // G0/G1 and M163..M166
  void Rrf(int code, std::int64_t line);                  // M563 and M567
  void MarlinCommit(int tool, const std::vector<double>& collector, std::int64_t line);
  bool MarlinFactors(std::int64_t line);  // M165 / G1 letters; false when none
  void Select(int tool, std::int64_t line);
  void Refresh();  // the mix in force from the active tool
  const Word* Find(char letter) const;
  double Number(const Word& w, std::int64_t line) const;
  int Integer(const Word& w, std::int64_t line, int lo, int hi, const char* what) const;
  std::vector<double> List(const Word& w, std::int64_t line) const;

  MixReaderOptions options_;
  std::vector<Word> words_;
  std::vector<double> collector_;
  std::vector<Tool> tools_;
  std::vector<bool> selected_;  // tools a T-code selected
  int active_ = 0;              // -1: none (RRF after T-1)
  bool started_ = false;        // a command set or selected the mix in force
  bool has_mix_ = false;
  std::vector<double> mix_;
  double flow_ = 1;
  std::int64_t revision_ = 0, mix_lines_ = 0;
  unsigned seen_ = 0;
};

}  // namespace fusedep
