// The printer description: machine geometry, speeds, firmware flavour and start/end code, loaded
// and validated from a JSON file that users edit for their machine.
//
// File format (keys, units and defaults; data/printers/mixing-5.json is a commented example):
//
//   key                 type                     unit   default  meaning
//   gcode_flavor        string                   -      required "marlin" or "rrf" (the names of
//                                                                 the slicers' gcode_flavor; the
//                                                                 aliases "marlin2" and
//                                                                 "reprapfirmware" are accepted)
//   pixel_pitch         number > 0               mm     required path length of one pixel (step)
//   line_width          number > 0               mm     required width of the extruded bead
//   layer_height        number > 0               mm     required thickness of the bead
//   filament_diameter   number > 0               mm     required diameter of every input filament
//   print_speed         number > 0               mm/s   required speed of printing moves
//   travel_speed        number > 0               mm/s   required speed of non-printing moves
//   origin              [x, y, z] finite, z > 0  mm     required bed position of the centre of
//                                                                 the image's bottom-left pixel
//                                                                 (seen from above), z = nozzle
//                                                                 height of the printed layer
//   start_gcode         code (see below)         -      required run before the image (homing,
//                                                                 heating, purge line)
//   end_gcode           code (see below)         -      required run after the image
//   merge_tolerance     number in [0, 1)         -      0.01     consecutive steps merge into one
//                                                                 move while every mix fraction
//                                                                 spans at most this much
//   marlin_mixing       "g1" | "m165" | "m163"   -      "m165"   how Marlin receives each mix
//                                                                 (see gcode.h)
//   rrf_tool            integer >= 0             -      0        RepRapFirmware mixing tool number
//   travel_lift         number >= 0              mm     1.0      extra Z during the travel to the
//                                                                 first move
//   mix_decimals        integer in [2, 8]        -      4        decimals of printed mix fractions
//   bed_size            [x, y] > 0               mm     absent   when given, every move must stay
//                                                                 inside [0, x] x [0, y]
//   marlin_vtool        integer in [0, 15]       -      absent   commit each M163 mix with
//                                                                 "M164 S<n>" (and select T<n>
//                                                                 in the start code); absent:
//                                                                 a bare M164 (the active tool)
//   mix_units           "fraction" | "percent"   -      fraction Marlin's mix factors as
//                                                                 fractions summing to 1, or as
//                                                                 percentages summing to 100
//                                                                 (RepRapFirmware: always
//                                                                 fractions)
//   inputs              integer in [2, 8]        -      absent   the hotend's filament inputs;
//                                                                 the materials must number as
//                                                                 many (absent: any number)
//   materials           string                   -      absent   the materials file to use when
//                                                                 none is given: a name in
//                                                                 data/materials ("cmy-pla") or
//                                                                 a path (relative to this file)
//   nozzle              string                   -      absent   the same for the nozzle file
//                                                                 (data/nozzles)
//   name                string                   -      ""       shown in the G-code header
//   notes               string or [string]       -      ""       free text for the reader; ignored
//   sources             {key: string or [string]} -     absent   where each key's value comes
//                                                                 from (a repository and path, a
//                                                                 document) or "guess"; every key
//                                                                 must be one of this table's
//
// Bounds (what a real machine needs, with room to spare; beyond them G-code fields would overflow):
// pixel_pitch, line_width and layer_height at most kMaxBeadSize mm; filament_diameter in
// [kMinFilamentDiameter, kMaxFilamentDiameter] mm; speeds at most kMaxSpeed mm/s; origin x and y
// within +-kMaxPosition mm, z and travel_lift at most kMaxHeight mm; bed sizes at most
// kMaxPosition mm. `name` is one line (util/text.h: UTF-8, no control characters, at most
// kMaxPrinterNameBytes bytes); start and end code may hold line breaks and tabs but no other
// control characters, at most kMaxCodeBytes bytes each.
//
// Code is a string, an array of strings (lines), or an object {"marlin": code, "rrf": code}
// (both keys required) so that one file serves both flavours (--gcode-flavor overrides the file's).
// Any other key is an error (it is most likely a misspelt one). JSON comments are allowed.
//
// Profiles. The shipped printer files (data/printers/*.json) are named by their file name without
// ".json" ("a20m"): every command that takes --printer takes such a name or a file
// (ResolvePrinterPath), and `fusedep printers` lists them (PrinterProfiles).
#pragma once
#include <array>
#include <cstddef>
#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace fusedep {

inline constexpr double kMaxBeadSize = 100.0;         // mm
inline constexpr double kMinFilamentDiameter = 0.5;   // mm (1.75 and 2.85 mm are the standards)
inline constexpr double kMaxFilamentDiameter = 10.0;  // mm
inline constexpr double kMaxSpeed = 10000.0;          // mm/s
inline constexpr double kMaxPosition = 1.0e5;         // mm
inline constexpr double kMaxHeight = 1000.0;          // mm
inline constexpr double kMaxCoordinate = 1.0e7;       // mm: |X|, |Y|, Z of any move
inline constexpr double kMaxFilament = 1.0e9;         // mm of filament in one print
inline constexpr std::size_t kMaxPrinterNameBytes = 200;
inline constexpr std::size_t kMaxCodeBytes = 1u << 20;

// G-code dialect of the firmware that runs the print.
enum class GcodeFlavor { kMarlin, kRrf };

// How a Marlin mixing extruder (MIXING_EXTRUDER) is told each move's mix.
enum class MarlinMixing {
  kG1,    // A B C D H I factors on every G1 (needs DIRECT_MIXING_IN_G1)
  kM165,  // an M165 A.. B.. line before each move (needs DIRECT_MIXING_IN_G1)
  kM163,  // M163 S<i> P<f> per channel, then M164, before each move (plain MIXING_EXTRUDER)
};

// Parses a flavour name, case-insensitively: "marlin" (alias "marlin2") or "rrf" (alias
// "reprapfirmware"). Throws Error listing the valid names otherwise.
GcodeFlavor ParseGcodeFlavor(const std::string& name);
// The canonical name: "marlin" or "rrf".
const char* GcodeFlavorName(GcodeFlavor flavor);

// Parses "g1", "m165" or "m163"; throws Error listing the valid names otherwise.
MarlinMixing ParseMarlinMixing(const std::string& name);
const char* MarlinMixingName(MarlinMixing mixing);

// Start or end code, one version per flavour (equal when the file gives one for both).
struct FlavoredCode {
  std::string marlin;  // lines joined by '\n'
  std::string rrf;
  const std::string& For(GcodeFlavor flavor) const {
    return flavor == GcodeFlavor::kMarlin ? marlin : rrf;
  }
};

// Marlin's mix factors: fractions summing to 1, or percentages summing to 100 (ZONESTAR's Marlin
// normalises only sums of at least 1 and documents 0 to 100; stock Marlin scales by the largest
// factor, so either works there).
enum class MixUnits { kFraction, kPercent };

struct PrinterDescription {
  std::string name;
  std::filesystem::path file;  // where it was loaded from (empty: not from a file)
  GcodeFlavor flavor = GcodeFlavor::kMarlin;
  double pixel_pitch = 0.4;                          // mm of path per pixel
  double line_width = 0.4;                           // mm
  double layer_height = 0.2;                         // mm
  double filament_diameter = 1.75;                   // mm
  double print_speed = 20.0;                         // mm/s
  double travel_speed = 100.0;                       // mm/s
  std::array<double, 3> origin = {20.0, 20.0, 0.2};  // mm: bottom-left pixel centre, layer Z
  FlavoredCode start_gcode;
  FlavoredCode end_gcode;
  double merge_tolerance = 0.01;
  MarlinMixing marlin_mixing = MarlinMixing::kM165;
  int rrf_tool = 0;
  double travel_lift = 1.0;  // mm
  int mix_decimals = 4;
  std::optional<std::array<double, 2>> bed_size;  // mm
  int marlin_vtool = -1;                          // -1: bare M164
  MixUnits mix_units = MixUnits::kFraction;
  int inputs = 0;         // 0: any number of materials
  std::string materials;  // the file's "materials" as written (empty: none)
  std::string nozzle;     // the file's "nozzle" as written (empty: none)

  // Filament cross-section in mm^2: pi (d/2)^2.
  double FilamentArea() const;
  // Filament length (mm) one step extrudes: pitch * line_width * layer_height / FilamentArea().
  double FilamentPerStep() const;
};

// Builds a description from parsed JSON; `source` names it in error messages (a file name).
// Throws Error naming the source and the field for anything missing, mistyped or out of range.
PrinterDescription PrinterFromJson(const nlohmann::json& json,
                                   const std::string& source = "printer description");

// Reads and validates a printer file; throws Error naming the file (and field) on failure.
PrinterDescription LoadPrinter(const std::filesystem::path& path);

// The shipped printer profiles: name (file name without ".json") and path, sorted by name.
std::vector<std::pair<std::string, std::filesystem::path>> PrinterProfiles();
// `name_or_file` as a printer file: an existing file is itself; otherwise a profile's name. Throws
// Error naming it and listing the profiles when it is neither.
std::filesystem::path ResolvePrinterPath(const std::string& name_or_file);
// Whether a value written for a printer, materials or nozzle file has the form of a name (no
// folder, not ending in .json) rather than of a path; ResolvePrinterPath, PrinterDataFile and
// paint's options file share the rule.
bool LooksLikeName(const std::string& value);
// LoadPrinter(ResolvePrinterPath(name_or_file)).
PrinterDescription LoadPrinterByName(const std::string& name_or_file);
// The materials (`kind` "materials") or nozzle ("nozzles") file a printer names: a name of a
// shipped file (data/<kind>/<name>.json) or a path, relative to the printer file's folder. Empty
// when the printer names none. Throws Error when it names one that does not exist.
std::filesystem::path PrinterDataFile(const PrinterDescription& printer, const std::string& kind);
// Throws Error unless `count` materials fit the printer's inputs (any count when it has none).
void CheckPrinterInputs(const PrinterDescription& printer, int count, const std::string& source);

// Checks, before any work, that a width x height px print fits this printer: inside the bed when
// it has one, and with every coordinate within kMaxCoordinate and the filament it extrudes within
// kMaxFilament (so that no G-code field overflows). Throws Error starting with `source`.
void CheckPrintFits(const PrinterDescription& printer, int width, int height,
                    const std::string& source);

}  // namespace fusedep
