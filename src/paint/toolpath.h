// Reading a slicer's G-code: a streaming interpreter of the moves, the extrusion mode and the
// layer and feature markers of PrusaSlicer, OrcaSlicer and Cura, keeping every line's text so
// that the painted G-code can pass everything it does not change through unchanged.
//
// What is understood (anything else, including every M-code but M82/M83, is passed through):
//   G0, G1   X Y Z E F words; G90/G91 absolute or relative X Y Z; M82/M83 absolute or relative E;
//   G92      sets the current position of any axis it names (usually E0);
//   G2, G3   refused with an error naming the slicer setting that turns arcs off;
//   G20      refused (fusedep needs millimetres; G21 is accepted).
// Markers (comments, at the start of the line):
//   layers:   PrusaSlicer ";LAYER_CHANGE", OrcaSlicer "; CHANGE_LAYER", Cura ";LAYER:<n>"
//   features: PrusaSlicer and Cura ";TYPE:<name>", OrcaSlicer "; FEATURE: <name>"
//   bead:     PrusaSlicer ";WIDTH:" and ";HEIGHT:", OrcaSlicer "; LINE_WIDTH:" and ";
//   LAYER_HEIGHT:"
//   ";Z:<z>" (PrusaSlicer) is read as the layer's height.
// Extrusion. E is mm of filament. Every move gets its E delta (the change of the E axis). The
// extrusion mode must be set (M82 or M83) before the first move with E, and extruding moves under
// both modes in one file are refused ("mixed extrusion mode"), but for the start code: extrusion
// before the first layer marker may use the other mode (Cura's stock prime runs under M82 before
// its M83), unless the file has no layer marker at all. Retractions: a move with E < 0
// pulls `-E` mm back; the following E > 0 first pays that back (an unretraction), and only what
// it extrudes beyond it is new material through the chamber (DepositMm). A travel is a move with
// no deposited material.
// Retractions are per tool: a multi-material file retracts one tool before a tool change and
// unretracts it when it comes back, and that tool's unretraction pays back only its own.
// Bad input (non-finite, unparsable or out-of-range numbers, a word twice in one move, a line
// longer than kMaxGcodeLine bytes, more than kMaxGcodeLines lines) is an Error naming the line
// number.
//
// The plate (slicer_markers.h). Object labels give each move its object (Toolpath::objects);
// the first label family a file uses is the one read, so a file that labels objects twice
// (comments and M486) is read once. T<n> (n < kMaxTools) selects tool n (tool 0 before any);
// each is recorded with the E axis and retractions at that point (ToolLine), as is every M104 or
// M109 that names a tool by a T word, so that a painted file can drive one extruder. The XY
// position is unknown until a move or G92 sets X and Y, and again after a G28 that homes them
// (a move that starts or ends there is not xy_known: a prime at the home position).
//
// Number grammar. A command is G or M and a whole number that fits an int (G1, G01; "G" alone or
// a 20-digit number is refused); a subcommand (G29.1) is passed through. A word is a letter and
// its number: an optional sign, digits with at most one decimal point, at least one digit (no
// exponent, nan or inf). Words may stand without spaces between them (G1X10Y20), except that a
// number directly followed by E is refused: firmware (Marlin) reads X1e3 as X1 and E3, other
// readers (PrusaSlicer's, strtod) as X1000, and the two disagree about whether the move extrudes.
// Line numbers and checksums (N10 ... *77), which a printer host adds when it sends a file and
// which a painted file would leave wrong, are refused; so are ;WIDTH: and ;HEIGHT: markers above
// kMaxBeadSize (100 mm).
// Bad input (non-finite, unparsable or out-of-range numbers, a word twice in one move, the cases
// above, a line longer than kMaxGcodeLine bytes, more than kMaxGcodeLines lines or
// kMaxToolpathMoves moves) is an Error naming the line number; text from the file in a message
// is made printable (util/text.h).
#pragma once
#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace fusedep {

// The reader's bounds (README, "Limits"): the file, its lines (8 bytes each besides the text) and
// its moves (ToolpathMove, about 100 bytes each) are held in memory for the writer; at the bounds
// that is at most about 2 GiB.
inline constexpr std::size_t kMaxGcodeLine = 4096;            // bytes
inline constexpr std::int64_t kMaxGcodeLines = 32'000'000;    // lines
inline constexpr std::int64_t kMaxToolpathMoves = 8'000'000;  // G0/G1 moves
inline constexpr std::uint64_t kMaxGcodeBytes = 1ull << 30;   // a file, bytes
inline constexpr int kMaxEDecimals = 8;                       // decimals of an E word
inline constexpr int kMaxTools = 16;  // T0..T15; a higher T number passes through unread

// The feature kinds fusedep distinguishes (each slicer's names map onto these; FeatureOf).
enum class Feature : std::uint8_t {
  kUnknown,            // no marker yet, or a name none of the slicers uses
  kExternalPerimeter,  // Prusa "External perimeter", Orca "Outer wall", Cura "WALL-OUTER"
  kOverhangPerimeter,  // Prusa "Overhang perimeter", Orca "Overhang wall"
  kPerimeter,          // Prusa "Perimeter", Orca "Inner wall", Cura "WALL-INNER"
  kTopSolid,           // Prusa "Top solid infill", Orca "Top surface", Cura "SKIN" (see below)
  kBottomSolid,        // Orca "Bottom surface"; Prusa "Solid infill" on the first layer
  kSolidInfill,        // Prusa "Solid infill", Orca "Internal solid infill"
  kInfill,             // Prusa "Internal infill", Orca "Sparse infill", Cura "FILL"
  kBridge,             // Prusa "Bridge infill", Orca "Bridge" / "Internal Bridge"
  kGapFill,            // Prusa "Gap fill", Orca "Gap infill"
  kSkirt,              // Prusa "Skirt/Brim", Orca "Skirt" / "Brim", Cura "SKIRT"
  kSupport,            // Prusa "Support material", Orca "Support", Cura "SUPPORT"
  kSupportInterface,   // Prusa "Support material interface", Orca "Support interface", Cura
                       // "SUPPORT-INTERFACE"
  kWipeTower,          // Prusa "Wipe tower", Orca "Prime tower", Cura "PRIME-TOWER"
  kCustom,             // Prusa "Custom", Orca "Custom": the start and end code
  kCount
};
// Cura's "SKIN" is its top and bottom skin together; it is read as kTopSolid (seen).

// The canonical name of a feature ("external_perimeter", "infill", ...; the visibility keys).
const char* FeatureName(Feature f);
// The feature of a slicer's marker name (case-insensitive); kUnknown when none matches.
Feature FeatureOf(std::string_view slicer_name);

// One G0/G1 move as the printer runs it.
struct ToolpathMove {
  std::int64_t line = 0;               // 0-based line index in the file
  std::array<double, 3> from{}, to{};  // mm, machine coordinates
  double e = 0;                        // E delta, mm of filament (< 0: a retraction)
  double deposit = 0;                  // mm of filament that leaves the nozzle as new material
  double feed = 0;                     // mm/min in force
  int layer = -1;                      // layer index from the markers (-1 before the first)
  float width = 0, height = 0;         // bead from the markers (0 if unknown), mm
  Feature feature = Feature::kUnknown;
  std::int8_t e_decimals = -1;           // decimals of the E word as written (-1: no E word)
  std::uint16_t e_begin = 0, e_end = 0;  // the E word's number: byte offsets in the line
  std::uint16_t f_begin = 0, f_end = 0;  // the F word's number (f_end 0: no F word)
  bool relative_e = false;               // the extrusion mode in force (M83)
  bool xy_known = false;                 // X and Y known at both ends (see above)
  std::int8_t tool = 0;                  // the tool selected (T<n>)
  std::int16_t object = -1;              // index into Toolpath::objects; -1 outside any label
  bool Extrudes() const { return deposit > 0; }
  bool MovesXy() const { return from[0] != to[0] || from[1] != to[1]; }
};

// A line a painted file rewrites when one extruder prints for several tools (paint_writer.h):
// a tool change, or a temperature command naming a tool by its T word.
struct ToolLine {
  enum Kind : std::uint8_t { kChange, kTemperature };
  std::int64_t line = 0;  // 0-based
  Kind kind = kChange;
  int tool = 0;    // kChange: the tool selected; kTemperature: the tool of the T word
  int active = 0;  // the tool in use before the line
  // kChange: E (mm) that gives the incoming tool the retraction it was left with: the outgoing
  // tool's pending retraction minus the incoming one's (> 0: push filament forward).
  double balance = 0;
  double e_position = 0;                       // the E axis at the line
  bool relative_e = false;                     // the extrusion mode at the line
  std::uint16_t word_begin = 0, word_end = 0;  // kTemperature: the T word's bytes in the line
};

// The streaming interpreter: feed it lines in order; it calls `on_move` for every G0/G1 move.
class GcodeInterpreter {
 public:
  using MoveFn = std::function<void(const ToolpathMove&)>;
  explicit GcodeInterpreter(MoveFn on_move);
  // One line without its line break. Throws Error naming the line number for bad input.
  void Feed(std::string_view line);
  // After the last line: throws the errors only the whole file shows (mixed extrusion modes in a
  // file without layer markers).
  void Finish() const;
  std::int64_t lines() const { return line_; }
  bool relative_e() const { return relative_e_; }
  // The layer heights from the markers (or the first extruding Z), per layer index.
  const std::vector<double>& layer_z() const { return layer_z_; }
  const std::vector<std::string>& objects() const { return objects_; }
  const std::vector<ToolLine>& tool_lines() const { return tool_lines_; }

 private:
  void Comment(std::string_view comment);
  void Object(std::string_view line);  // object labels (slicer_markers.h)
  void Tool(std::string_view line);    // T<n>, and tools named by temperature commands
  void Home(std::string_view words);   // G28: the homed axes' positions become unknown
  void Move(std::string_view words, bool rapid);
  // Throws unless |v| is within print/printer.h's kMaxCoordinate (X Y Z F) or kMaxFilament (E)
  // and an E word has at most kMaxEDecimals decimals.
  void CheckRange(char letter, double v, int decimals) const;
  [[noreturn]] void MixedMode(std::int64_t line) const;
  MoveFn on_move_;
  const char* raw_line_ = nullptr;  // the line being read, as fed
  std::int64_t line_ = 0;
  std::array<double, 4> pos_{};  // X Y Z E
  bool relative_xyz_ = false, relative_e_ = false, e_mode_set_ = false;
  bool extruded_absolute_ = false, extruded_relative_ = false;
  bool start_absolute_ = false, start_relative_ = false;  // extrusion before the first layer
  std::int64_t mixed_line_ = 0;  // where the start code's extrusion first mixed the modes
  double feed_ = 0;
  std::array<double, kMaxTools> retracted_{};  // per tool, mm of filament
  std::array<bool, 2> xy_known_{};
  int tool_ = 0;
  int object_ = -1;
  int m486_ = -1;             // the M486 object last started (names follow it)
  unsigned char family_ = 0;  // the label family this file uses (MarkerFamily), 0 before one
  std::vector<std::string> objects_;
  std::vector<std::string> m486_names_;
  std::vector<ToolLine> tool_lines_;
  int layer_ = -1;
  float width_ = 0, height_ = 0;
  Feature feature_ = Feature::kUnknown;
  std::vector<double> layer_z_;
};

// A whole file read: its text (kept, for the writer), the start offset of every line and the
// moves in file order.
struct Toolpath {
  std::string text;
  std::vector<std::uint64_t>
      line_start;  // lines + 1 entries (the last: where a next line would start)
  std::vector<ToolpathMove> moves;
  std::vector<double> layer_z;
  std::vector<std::string> objects;  // object labels in order of first appearance
  std::vector<ToolLine> tool_lines;  // in file order
  bool relative_e = false;
  // The tools whose moves deposit, as a bit set (bit n: tool n).
  std::uint32_t ToolsUsed() const;
  std::string_view Line(std::int64_t i) const;  // without its line break ("\r\n" or "\n")
  std::int64_t lines() const { return static_cast<std::int64_t>(line_start.size()) - 1; }
};

// Reports a long step's progress: the fraction done in [0, 1] (a few hundred calls at most).
using FractionFn = std::function<void(double fraction)>;

// Reads G-code text (e.g. a file's bytes): every line through a GcodeInterpreter. `progress`
// (may be empty) gets the fraction of the text read.
Toolpath ReadToolpath(std::string text, const FractionFn& progress = {});
// Reads a file (at most kMaxGcodeBytes); errors name the file.
Toolpath LoadToolpath(const std::string& path, const FractionFn& progress = {});

}  // namespace fusedep
