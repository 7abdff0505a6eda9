// Loading and validating printer descriptions (see printer.h for the file format).
#include "print/printer.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <numbers>
#include <set>

#include "color/materials.h"
#include "util/error.h"
#include "util/files.h"
#include "util/json.h"
#include "util/text.h"

namespace fusedep {

namespace {

using nlohmann::json;

const std::set<std::string>& KnownKeys() {
  static const std::set<std::string> keys = {"name",
                                             "notes",
                                             "gcode_flavor",
                                             "pixel_pitch",
                                             "line_width",
                                             "layer_height",
                                             "filament_diameter",
                                             "print_speed",
                                             "travel_speed",
                                             "origin",
                                             "start_gcode",
                                             "end_gcode",
                                             "merge_tolerance",
                                             "marlin_mixing",
                                             "rrf_tool",
                                             "travel_lift",
                                             "mix_decimals",
                                             "bed_size",
                                             "marlin_vtool",
                                             "mix_units",
                                             "inputs",
                                             "materials",
                                             "nozzle",
                                             "sources"};
  return keys;
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

// Reads fields of one JSON object, every error naming the source and the field.
class Fields {
 public:
  Fields(const json& object, const std::string& source) : object_(object), source_(source) {}

  [[noreturn]] void Fail(const std::string& field, const std::string& problem) const {
    throw Error(fmt::format("{}: field '{}': {}", source_, field, problem));
  }

  bool Has(const std::string& field) const { return object_.contains(field); }

  const json& Require(const std::string& field) const {
    if (!Has(field)) Fail(field, "missing (it is required)");
    return object_.at(field);
  }

  double Number(const std::string& field, const json& value) const {
    if (!value.is_number()) Fail(field, fmt::format("must be a number, got {}", JsonBrief(value)));
    const double x = value.get<double>();
    if (!std::isfinite(x)) Fail(field, "must be a finite number");
    return x;
  }

  // A required number in (0, hi] (a length or speed), or [lo, hi] when lo > 0.
  double Positive(const std::string& field, double hi, double lo = 0) const {
    const double x = Number(field, Require(field));
    if (!(x > lo || (lo > 0 && x == lo)) || !(x <= hi))
      Fail(field, lo > 0 ? fmt::format("must be positive, in [{}, {}], got {}", lo, hi, x)
                         : fmt::format("must be positive and at most {}, got {}", hi, x));
    return x;
  }

  // An optional number in [0, hi].
  double NonNegative(const std::string& field, double fallback,
                     double hi = std::numeric_limits<double>::max()) const {
    if (!Has(field)) return fallback;
    const double x = Number(field, object_.at(field));
    if (!(x >= 0)) Fail(field, fmt::format("must not be negative, got {}", x));
    if (!(x <= hi)) Fail(field, fmt::format("must be at most {}, got {}", hi, x));
    return x;
  }

  // Fails when `problem` (from a rule of util/text.h) is not empty.
  void CheckText(const std::string& field, const std::string& problem) const {
    if (!problem.empty()) Fail(field, problem);
  }

  int Integer(const std::string& field, int fallback, int lo, int hi) const {
    if (!Has(field)) return fallback;
    const json& v = object_.at(field);
    if (!v.is_number_integer())
      Fail(field, fmt::format("must be an integer, got {}", JsonBrief(v)));
    const auto x = v.get<long long>();
    if (x < lo || x > hi) Fail(field, fmt::format("must be in [{}, {}], got {}", lo, hi, x));
    return static_cast<int>(x);
  }

  std::string String(const std::string& field, const json& value) const {
    if (!value.is_string()) Fail(field, fmt::format("must be a string, got {}", JsonBrief(value)));
    return value.get<std::string>();
  }

  // A string, or an array of strings (lines); returned as lines joined by '\n'.
  std::string Lines(const std::string& field, const json& value) const {
    if (value.is_string()) return value.get<std::string>();
    if (!value.is_array()) Fail(field, "must be a string or an array of strings (lines)");
    std::string out;
    for (std::size_t i = 0; i < value.size(); ++i) {
      if (!value[i].is_string())
        Fail(field, fmt::format("line {} must be a string, got {}", i + 1, JsonBrief(value[i])));
      if (i) out += '\n';
      out += value[i].get<std::string>();
    }
    return out;
  }

  // Code for both flavours: lines, or {"marlin": lines, "rrf": lines}.
  FlavoredCode Code(const std::string& field) const {
    const json& value = Require(field);
    if (!value.is_object()) {
      const std::string lines = Lines(field, value);
      return {lines, lines};
    }
    for (const auto& [key, v] : value.items()) {
      if (key != "marlin" && key != "rrf")
        Fail(field, fmt::format("unknown flavour key '{}' (use \"marlin\" and \"rrf\")", key));
    }
    for (const char* key : {"marlin", "rrf"}) {
      if (!value.contains(key))
        Fail(field, fmt::format("per-flavour code needs both \"marlin\" and \"rrf\"; \"{}\" "
                                "is missing",
                                key));
    }
    return {Lines(field + ".marlin", value.at("marlin")), Lines(field + ".rrf", value.at("rrf"))};
  }

  // Code, each version checked for what may reach the G-code (no control characters).
  FlavoredCode CheckedCode(const std::string& field) const {
    FlavoredCode code = Code(field);
    CheckText(field, CodeTextProblem(code.marlin, kMaxCodeBytes));
    CheckText(field, CodeTextProblem(code.rrf, kMaxCodeBytes));
    return code;
  }

  // An array of exactly `n` finite numbers.
  std::vector<double> Vector(const std::string& field, const json& value, std::size_t n) const {
    if (!value.is_array() || value.size() != n)
      Fail(field, fmt::format("must be an array of {} numbers, got {}", n, JsonBrief(value)));
    std::vector<double> out;
    for (const json& v : value) out.push_back(Number(field, v));
    return out;
  }

 private:
  const json& object_;
  const std::string& source_;
};

// The keys of a profile: the virtual tool, the mix units, the inputs, the files it names and
// the sources of its values.
void ReadProfileFields(const Fields& f, const json& j, PrinterDescription& p) {
  p.marlin_vtool = f.Integer("marlin_vtool", -1, 0, 15);
  if (f.Has("mix_units")) {
    const std::string units = f.String("mix_units", j.at("mix_units"));
    if (units == "fraction")
      p.mix_units = MixUnits::kFraction;
    else if (units == "percent")
      p.mix_units = MixUnits::kPercent;
    else
      f.Fail("mix_units", fmt::format("must be \"fraction\" or \"percent\", got '{}'", units));
  }
  p.inputs = f.Integer("inputs", 0, 2, kMaxMaterials);
  for (const char* key : {"materials", "nozzle"}) {
    if (!f.Has(key)) continue;
    std::string& value = std::string(key) == "materials" ? p.materials : p.nozzle;
    value = f.String(key, j.at(key));
    f.CheckText(key, LineTextProblem(value, 4096));
    if (value.empty()) f.Fail(key, "must name a file");
  }
  if (f.Has("sources")) {
    const json& sources = j.at("sources");
    if (!sources.is_object()) f.Fail("sources", "must be an object of key: source");
    for (const auto& [key, value] : sources.items()) {
      if (!KnownKeys().count(key))
        f.Fail("sources", fmt::format("'{}' is not a key of a printer file", key));
      f.Lines("sources." + key, value);
    }
  }
}

// The name of a profile in `path` when it is one (a .json file), else "".
std::string ProfileName(const std::filesystem::path& path) {
  return path.extension() == ".json" ? path.stem().string() : "";
}

}  // namespace

GcodeFlavor ParseGcodeFlavor(const std::string& name) {
  const std::string n = Lower(name);
  if (n == "marlin" || n == "marlin2") return GcodeFlavor::kMarlin;
  if (n == "rrf" || n == "reprapfirmware") return GcodeFlavor::kRrf;
  throw Error(fmt::format(
      "unknown G-code flavour '{}': valid flavours are marlin (alias marlin2) and rrf (alias "
      "reprapfirmware)",
      name));
}

const char* GcodeFlavorName(GcodeFlavor flavor) {
  return flavor == GcodeFlavor::kMarlin ? "marlin" : "rrf";
}

MarlinMixing ParseMarlinMixing(const std::string& name) {
  const std::string n = Lower(name);
  if (n == "g1") return MarlinMixing::kG1;
  if (n == "m165") return MarlinMixing::kM165;
  if (n == "m163") return MarlinMixing::kM163;
  throw Error(
      fmt::format("unknown Marlin mixing mode '{}': valid modes are g1, m165 and m163", name));
}

const char* MarlinMixingName(MarlinMixing mixing) {
  switch (mixing) {
    case MarlinMixing::kG1:
      return "g1";
    case MarlinMixing::kM165:
      return "m165";
    case MarlinMixing::kM163:
      return "m163";
  }
  return "?";
}

double PrinterDescription::FilamentArea() const {
  const double r = 0.5 * filament_diameter;
  return std::numbers::pi * r * r;
}

double PrinterDescription::FilamentPerStep() const {
  return pixel_pitch * line_width * layer_height / FilamentArea();
}

PrinterDescription PrinterFromJson(const json& j, const std::string& source) {
  if (!j.is_object()) throw Error(fmt::format("{}: must be a JSON object", source));
  for (const auto& [key, value] : j.items()) {
    if (!KnownKeys().count(key)) {
      std::string known;
      for (const std::string& k : KnownKeys()) known += (known.empty() ? "" : ", ") + k;
      throw Error(fmt::format("{}: unknown field '{}' (known fields: {})", source, key, known));
    }
  }
  const Fields f(j, source);
  PrinterDescription p;
  if (f.Has("name")) {
    p.name = f.String("name", j.at("name"));
    f.CheckText("name", LineTextProblem(p.name, kMaxPrinterNameBytes));
  }
  if (f.Has("notes")) f.Lines("notes", j.at("notes"));  // checked for type, otherwise ignored

  const std::string flavor = f.String("gcode_flavor", f.Require("gcode_flavor"));
  try {
    p.flavor = ParseGcodeFlavor(flavor);
  } catch (const Error& e) {
    f.Fail("gcode_flavor", e.what());
  }
  p.pixel_pitch = f.Positive("pixel_pitch", kMaxBeadSize);
  p.line_width = f.Positive("line_width", kMaxBeadSize);
  p.layer_height = f.Positive("layer_height", kMaxBeadSize);
  p.filament_diameter = f.Positive("filament_diameter", kMaxFilamentDiameter, kMinFilamentDiameter);
  p.print_speed = f.Positive("print_speed", kMaxSpeed);
  p.travel_speed = f.Positive("travel_speed", kMaxSpeed);

  const std::vector<double> origin = f.Vector("origin", f.Require("origin"), 3);
  if (!(std::abs(origin[0]) <= kMaxPosition && std::abs(origin[1]) <= kMaxPosition))
    f.Fail("origin", fmt::format("x and y must be within +-{} mm, got {} and {}", kMaxPosition,
                                 origin[0], origin[1]));
  if (!(origin[2] > 0 && origin[2] <= kMaxHeight))
    f.Fail("origin",
           fmt::format("z (the layer's nozzle height) must be positive and at most {}, got {}",
                       kMaxHeight, origin[2]));
  p.origin = {origin[0], origin[1], origin[2]};

  p.start_gcode = f.CheckedCode("start_gcode");
  p.end_gcode = f.CheckedCode("end_gcode");

  p.merge_tolerance = f.NonNegative("merge_tolerance", p.merge_tolerance);
  if (!(p.merge_tolerance < 1))
    f.Fail("merge_tolerance", fmt::format("must be below 1, got {}", p.merge_tolerance));
  if (f.Has("marlin_mixing")) {
    const std::string mode = f.String("marlin_mixing", j.at("marlin_mixing"));
    try {
      p.marlin_mixing = ParseMarlinMixing(mode);
    } catch (const Error& e) {
      f.Fail("marlin_mixing", e.what());
    }
  }
  p.rrf_tool = f.Integer("rrf_tool", p.rrf_tool, 0, 1000000);
  p.travel_lift = f.NonNegative("travel_lift", p.travel_lift, kMaxHeight);
  p.mix_decimals = f.Integer("mix_decimals", p.mix_decimals, 2, 8);
  if (f.Has("bed_size")) {
    const std::vector<double> bed = f.Vector("bed_size", j.at("bed_size"), 2);
    if (!(bed[0] > 0 && bed[1] > 0 && bed[0] <= kMaxPosition && bed[1] <= kMaxPosition))
      f.Fail("bed_size", fmt::format("both sizes must be positive and at most {}, got {} and {}",
                                     kMaxPosition, bed[0], bed[1]));
    p.bed_size = std::array<double, 2>{bed[0], bed[1]};
  }
  ReadProfileFields(f, j, p);
  return p;
}

PrinterDescription LoadPrinter(const std::filesystem::path& path) {
  const json j = ParseJson(ReadFile(path, kMaxJsonFileBytes), path.string(), /*comments=*/true);
  PrinterDescription p = PrinterFromJson(j, path.string());
  p.file = path;
  return p;
}

std::vector<std::pair<std::string, std::filesystem::path>> PrinterProfiles() {
  std::vector<std::pair<std::string, std::filesystem::path>> out;
  std::error_code ec;
  const std::filesystem::path dir = DataFile("printers");
  for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = ProfileName(it->path());
    if (!name.empty() && it->is_regular_file(ec)) out.emplace_back(name, it->path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

bool LooksLikeName(const std::string& value) {
  return value.find('/') == std::string::npos &&
         std::filesystem::path(value).extension() != ".json";
}

std::filesystem::path ResolvePrinterPath(const std::string& name_or_file) {
  // A path (a folder in it, a .json file, an existing file) is a file, even a missing one: the
  // loader then names it.
  const std::filesystem::path given(name_or_file);
  std::error_code ec;
  if (!LooksLikeName(name_or_file) || std::filesystem::exists(given, ec)) return given;
  std::string known;
  for (const auto& [name, path] : PrinterProfiles()) {
    if (name == name_or_file) return path;
    known += (known.empty() ? "" : ", ") + name;
  }
  throw Error(
      fmt::format("printer '{}': no such file, and no printer profile of that name (profiles: {}; "
                  "`fusedep printers` describes them)",
                  name_or_file, known.empty() ? "none found" : known));
}

PrinterDescription LoadPrinterByName(const std::string& name_or_file) {
  return LoadPrinter(ResolvePrinterPath(name_or_file));
}

std::filesystem::path PrinterDataFile(const PrinterDescription& printer, const std::string& kind) {
  const std::string& value = kind == "materials" ? printer.materials : printer.nozzle;
  if (value.empty()) return {};
  const bool is_name = LooksLikeName(value);
  const std::filesystem::path path =
      is_name ? DataFile(kind + "/" + value + ".json") : printer.file.parent_path() / value;
  std::error_code ec;
  if (!std::filesystem::exists(path, ec))
    throw Error(fmt::format("{}: field '{}': {} does not exist", printer.file.string(),
                            kind == "materials" ? "materials" : "nozzle", path.string()));
  return path;
}

void CheckPrinterInputs(const PrinterDescription& printer, int count, const std::string& source) {
  if (printer.inputs > 0 && count != printer.inputs)
    throw Error(fmt::format(
        "{} has {} materials, but the printer '{}' ({}) has {} inputs: give a materials file "
        "with one material per input, in the order of the inputs (--materials)",
        source, count, printer.name, printer.file.string(), printer.inputs));
}

void CheckPrintFits(const PrinterDescription& printer, int width, int height,
                    const std::string& source) {
  const double x_end = printer.origin[0] + width * printer.pixel_pitch;
  const double y_end = printer.origin[1] + height * printer.pixel_pitch;
  if (printer.bed_size && (x_end > (*printer.bed_size)[0] || y_end > (*printer.bed_size)[1]))
    throw Error(fmt::format(
        "{}: a {}x{} px print at {} mm a pixel reaches X{:.1f} Y{:.1f}, outside the {} x {} mm "
        "bed; print smaller (--width) or use a printer file with a smaller pixel_pitch",
        source, width, height, printer.pixel_pitch, x_end, y_end, (*printer.bed_size)[0],
        (*printer.bed_size)[1]));
  const double reach =
      std::max({std::abs(printer.origin[0]), std::abs(printer.origin[1]), std::abs(x_end),
                std::abs(y_end), printer.origin[2] + printer.travel_lift});
  if (!(reach <= kMaxCoordinate))
    throw Error(
        fmt::format("{}: a {}x{} px print reaches {:.0f} mm from the bed's origin, more "
                    "than the {} mm a G-code coordinate may hold here",
                    source, width, height, reach, kMaxCoordinate));
  const double filament = static_cast<double>(width) * height * printer.FilamentPerStep();
  if (!(filament <= kMaxFilament))
    throw Error(
        fmt::format("{}: a {}x{} px print would extrude {:.3g} mm of filament, more than "
                    "the {} mm a G-code extrusion may hold here",
                    source, width, height, filament, kMaxFilament));
}

}  // namespace fusedep
