// The nozzle test plate's layout file (layout.json): writing, and reading with every field checked.
#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "calib/markers.h"
#include "calib/nozzle_plate.h"
#include "util/error.h"
#include "util/files.h"
#include "util/json.h"
#include "util/text.h"

namespace fusedep {

namespace {

constexpr const char* kFormat = "fusedep-nozzle-plate";
constexpr std::int64_t kVersion = 1;
constexpr double kMaxMm = kMaxPlateMm;

nlohmann::json Point(PlatePoint p) { return nlohmann::json::array({p.x, p.y}); }

double Mm(const JsonField& f) {
  const double v = f.Number();
  if (!std::isfinite(v) || std::abs(v) > kMaxMm)
    throw Error(fmt::format("{} is {}; it must be a position within +-{} mm", f.name(), v, kMaxMm));
  return v;
}

double Positive(const JsonField& f, double most = kMaxMm) {
  const double v = f.Number();
  if (!std::isfinite(v) || v <= 0 || v > most)
    throw Error(fmt::format("{} is {}; it must be > 0 and at most {}", f.name(), v, most));
  return v;
}

PlatePoint ReadPoint(const JsonField& f) {
  if (f.size() != 2) throw Error(fmt::format("{} must be [x, y]", f.name()));
  return {Mm(f[0]), Mm(f[1])};
}

int MaterialIndex(const JsonField& f, std::size_t materials) {
  return static_cast<int>(f.IntegerIn(0, static_cast<std::int64_t>(materials) - 1));
}

std::vector<std::pair<double, double>> Windows(const JsonField& f) {
  std::vector<std::pair<double, double>> out;
  for (std::size_t i = 0; i < f.size(); ++i) {
    if (f[i].size() != 2) throw Error(fmt::format("{} must be [start, end]", f[i].name()));
    out.push_back({Mm(f[i][0]), Mm(f[i][1])});
  }
  return out;
}

PlateStroke ReadStroke(const JsonField& f, std::size_t materials) {
  PlateStroke s;
  s.section = f["section"].String();
  s.z = Positive(f["z"]);
  for (std::size_t i = 0; i < f["path"].size(); ++i) s.path.push_back(ReadPoint(f["path"][i]));
  if (s.path.size() < 2) throw Error(fmt::format("{} needs two points or more", f["path"].name()));
  double last = -1;
  for (std::size_t i = 0; i < f["mixes"].size(); ++i) {
    const JsonField m = f["mixes"][i];
    s.mixes.push_back({Mm(m["at"]), MaterialIndex(m["material"], materials)});
    if (s.mixes.back().at <= last || (i == 0 && s.mixes.back().at != 0))
      throw Error(fmt::format("{}: mixes start at 0 and increase", f["mixes"].name()));
    last = s.mixes.back().at;
  }
  if (s.mixes.empty()) throw Error(fmt::format("{} is empty", f["mixes"].name()));
  return s;
}

PlateLine ReadLine(const JsonField& f, const PlateLayout& l) {
  PlateLine line;
  line.a = MaterialIndex(f["a"], l.materials.size());
  line.b = MaterialIndex(f["b"], l.materials.size());
  line.stroke =
      static_cast<int>(f["stroke"].IntegerIn(0, static_cast<std::int64_t>(l.strokes.size()) - 1));
  line.length = Positive(f["length"]);
  line.step_ab = Positive(f["steps"][0]["at"]);
  line.step_ba = Positive(f["steps"][1]["at"]);
  line.reference_a = Windows(f["reference"]["a"]);
  line.reference_b = Windows(f["reference"]["b"]);
  const double stroke = l.strokes[static_cast<std::size_t>(line.stroke)].Length();
  if (!(line.step_ab < line.step_ba && line.step_ba < line.length) ||
      std::abs(stroke - line.length) > 1e-3 * line.length || line.reference_a.empty() ||
      line.reference_b.empty() || line.a == line.b)
    throw Error(fmt::format("{}: its steps, length, references or stroke do not agree", f.name()));
  // The plate's volumes: its steps lie at segment and 2 segment, its end at 3 segment.
  const double segment = l.lag_volume / l.BeadArea() + l.reference_length;
  const double tolerance = 1e-6 * segment;
  if (std::abs(line.step_ab - segment) > tolerance ||
      std::abs(line.step_ba - 2 * segment) > tolerance ||
      std::abs(line.length - 3 * segment) > tolerance)
    throw Error(fmt::format(
        "{}: its steps at {:.6g} and {:.6g} mm and its length {:.6g} mm do not agree with the "
        "layout's lag_volume / (bead_width x layer_height) + reference_length = {:.6g} mm a "
        "segment; the layout was edited (write it again with fusedep calibrate plate)",
        f.name(), line.step_ab, line.step_ba, line.length, segment));
  return line;
}

}  // namespace

nlohmann::json PlateLayoutToJson(const PlateLayout& l) {
  nlohmann::json j;
  j["format"] = kFormat;
  j["version"] = kVersion;
  j["materials"] = l.materials;
  j["materials_file"] = l.materials_file;
  j["lightest"] = l.lightest;
  j["darkest"] = l.darkest;
  j["bead_width"] = l.bead_width;
  j["layer_height"] = l.layer_height;
  j["lag_volume"] = l.lag_volume;
  j["reference_length"] = l.reference_length;
  j["plate"] = {{"x0", l.x0}, {"y0", l.y0}, {"x1", l.x1}, {"y1", l.y1}};
  j["dictionary"] = l.dictionary;
  j["marker_cell"] = l.marker_cell;
  j["markers"] = nlohmann::json::array();
  for (const PlateMarker& m : l.markers) {
    nlohmann::json mj{{"id", m.id}, {"corners", nlohmann::json::array()}, {"cells", m.cells}};
    for (const PlatePoint& c : m.corners) mj["corners"].push_back(Point(c));
    j["markers"].push_back(mj);
  }
  j["lines"] = nlohmann::json::array();
  for (const PlateLine& line : l.lines) {
    nlohmann::json lj{
        {"a", line.a}, {"b", line.b}, {"stroke", line.stroke}, {"length", line.length}};
    lj["start"] = Point(l.strokes[static_cast<std::size_t>(line.stroke)].At(0));
    lj["end"] = Point(l.strokes[static_cast<std::size_t>(line.stroke)].At(line.length));
    lj["steps"] = {
        {{"at", line.step_ab}, {"from", l.materials[line.a]}, {"to", l.materials[line.b]}},
        {{"at", line.step_ba}, {"from", l.materials[line.b]}, {"to", l.materials[line.a]}}};
    lj["reference"] = {{"a", line.reference_a}, {"b", line.reference_b}};
    j["lines"].push_back(lj);
  }
  j["strokes"] = nlohmann::json::array();
  for (const PlateStroke& s : l.strokes) {
    nlohmann::json sj{{"section", s.section},
                      {"z", s.z},
                      {"path", nlohmann::json::array()},
                      {"mixes", nlohmann::json::array()}};
    for (const PlatePoint& q : s.path) sj["path"].push_back(Point(q));
    for (const PlateMix& m : s.mixes)
      sj["mixes"].push_back({{"at", m.at}, {"material", m.material}});
    j["strokes"].push_back(sj);
  }
  return j;
}

PlateLayout PlateLayoutFromJson(const nlohmann::json& json, const std::string& source) {
  const JsonField f(json, source);
  if (!json.is_object() || !f["format"].present() || f["format"].String() != kFormat)
    throw Error(fmt::format("{}: not a nozzle test plate layout (format \"{}\")", source, kFormat));
  if (f["version"].Integer() != kVersion)
    throw Error(
        fmt::format("{}: layout version {} is not {}", source, f["version"].Integer(), kVersion));
  PlateLayout l;
  for (std::size_t i = 0; i < f["materials"].size(); ++i)
    l.materials.push_back(f["materials"][i].String());
  if (l.materials.size() < 2 || l.materials.size() > static_cast<std::size_t>(kMaxMaterials))
    throw Error(fmt::format("{}: {} materials; a plate has 2 to {}", source, l.materials.size(),
                            kMaxMaterials));
  if (f["materials_file"].present()) l.materials_file = f["materials_file"].String();
  l.lightest = MaterialIndex(f["lightest"], l.materials.size());
  l.darkest = MaterialIndex(f["darkest"], l.materials.size());
  l.bead_width = Positive(f["bead_width"], kMaxPlateBeadWidth);
  l.layer_height = Positive(f["layer_height"], kMaxPlateLayerHeight);
  l.lag_volume = Positive(f["lag_volume"], kMaxNozzleVolume);
  l.reference_length = Positive(f["reference_length"], kMaxPlateReference);
  const JsonField plate = f["plate"];
  l.x0 = Mm(plate["x0"]), l.y0 = Mm(plate["y0"]), l.x1 = Mm(plate["x1"]), l.y1 = Mm(plate["y1"]);
  l.dictionary = f["dictionary"].String();
  if (!IsKnownDictionary(l.dictionary))
    throw Error(fmt::format("{}: unknown marker dictionary '{}'", source, Printable(l.dictionary)));
  l.marker_cell = Positive(f["marker_cell"]);
  for (std::size_t i = 0; i < f["markers"].size(); ++i) {
    const JsonField m = f["markers"][i];
    PlateMarker marker;
    marker.id = static_cast<int>(m["id"].IntegerIn(0, DictionarySize(l.dictionary) - 1));
    if (m["corners"].size() != 4)
      throw Error(fmt::format("{} must hold 4 corners", m["corners"].name()));
    for (std::size_t k = 0; k < 4; ++k) marker.corners[k] = ReadPoint(m["corners"][k]);
    for (std::size_t k = 0; k < m["cells"].size(); ++k) {
      if (m["cells"][k].size() != 4)
        throw Error(fmt::format("{} must be [x0, y0, x1, y1]", m["cells"][k].name()));
      marker.cells.push_back(
          {Mm(m["cells"][k][0]), Mm(m["cells"][k][1]), Mm(m["cells"][k][2]), Mm(m["cells"][k][3])});
    }
    l.markers.push_back(marker);
  }
  double bead = 0;
  std::size_t points = 0;
  for (std::size_t i = 0; i < f["strokes"].size(); ++i) {
    l.strokes.push_back(ReadStroke(f["strokes"][i], l.materials.size()));
    bead += l.strokes.back().Length();
    points += l.strokes.back().path.size();
    if (bead > kMaxPlateBeadMm || points > kMaxPlatePoints)
      throw Error(fmt::format("{}: the strokes hold more than {} points or {} m of bead", source,
                              kMaxPlatePoints, kMaxPlateBeadMm / 1000));
  }
  std::vector<bool> stroke_used(l.strokes.size(), false);
  for (std::size_t i = 0; i < f["lines"].size(); ++i) {
    l.lines.push_back(ReadLine(f["lines"][i], l));
    const auto stroke = static_cast<std::size_t>(l.lines.back().stroke);
    if (stroke_used[stroke])
      throw Error(
          fmt::format("{}: stroke {} is the stroke of two test lines; each line has its own",
                      f["lines"][i].name(), stroke));
    stroke_used[stroke] = true;
  }
  if (l.lines.empty()) throw Error(fmt::format("{}: the layout has no test lines", source));
  return l;
}

PlateLayout LoadPlateLayout(const std::string& path) {
  return PlateLayoutFromJson(ParseJson(ReadFile(path, 64ull << 20), path), path);
}

std::vector<int> MatchPlateMaterials(const PlateLayout& layout, const Materials& materials) {
  std::vector<int> out;
  for (const std::string& name : layout.materials) {
    const int i = materials.IndexOf(name);
    if (i < 0)
      throw Error(fmt::format("{} has no material '{}', which the plate uses (it has: {})",
                              materials.source, Printable(name),
                              fmt::join(materials.Names(), ", ")));
    out.push_back(i);
  }
  return out;
}

}  // namespace fusedep
