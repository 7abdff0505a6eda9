// The object's own extrusion, its frames and the colour source of each (frames.h).
#include "paint/frames.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "util/error.h"

namespace fusedep {

namespace {

Box Empty() { return {{1e300, 1e300, 1e300}, {-1e300, -1e300, -1e300}}; }

void Grow(Box& b, const ToolpathMove& m) {
  for (int i = 0; i < 3; ++i) {
    b.lo[i] = std::min({b.lo[i], m.from[i], m.to[i]});
    b.hi[i] = std::max({b.hi[i], m.from[i], m.to[i]});
  }
}

// The height of the layer a move is in: its ;HEIGHT: marker, else the step from the last layer
// below it with extrusion, else its Z (the first layer on the bed).
double LayerHeight(const Toolpath& path, const ToolpathMove& m) {
  if (m.height > 0) return m.height;
  for (auto layer = static_cast<std::size_t>(std::max(m.layer, 0)); layer-- > 0;)
    if (layer < path.layer_z.size() && path.layer_z[layer] < m.to[2])
      return m.to[2] - path.layer_z[layer];
  return std::max(0.0, m.to[2]);
}

// Which moves make the frames: the rule, else every extruding move with known XY, else every one.
int Fallback(const Toolpath& path, std::vector<std::string>& warnings) {
  bool rule = false, known = false, any = false;
  for (const ToolpathMove& m : path.moves) {
    rule = rule || IsObjectExtrusion(m);
    known = known || (m.Extrudes() && m.xy_known);
    any = any || m.Extrudes();
  }
  if (!any) throw Error("G-code: no move deposits material (nothing to paint)");
  if (rule) return 0;
  warnings.push_back(
      "the G-code marks no extrusion as the object's (no walls, skins or infill after a layer "
      "marker): the object's frame is every extruding move" +
      std::string(known ? " with a known position" : ""));
  return known ? 1 : 2;
}

bool InFrame(const ToolpathMove& m, int level) {
  if (level == 0) return IsObjectExtrusion(m);
  return m.Extrudes() && (level == 2 || m.xy_known);
}

std::string Stem(const std::string& file) {
  const auto dot = file.rfind('.');
  return dot == std::string::npos || dot == 0 ? file : file.substr(0, dot);
}

// A source for every object: a spec, or an entry that cannot be NAME=SOURCE (no '=': its kind is
// then reported unknown where the source is made).
bool IsPlainSpec(const std::string& entry) {
  return IsColorSourceSpec(entry) || entry.find('=') == std::string::npos;
}

}  // namespace

bool IsObjectExtrusion(const ToolpathMove& m) {
  if (!m.Extrudes() || !m.xy_known || m.layer < 0) return false;
  switch (m.feature) {
    case Feature::kExternalPerimeter:
    case Feature::kOverhangPerimeter:
    case Feature::kPerimeter:
    case Feature::kTopSolid:
    case Feature::kBottomSolid:
    case Feature::kSolidInfill:
    case Feature::kInfill:
    case Feature::kBridge:
    case Feature::kGapFill:
      return true;
    default:
      return false;
  }
}

Box ObjectFrames::Plate() const {
  Box b = Empty();
  b.floor = 1e300;
  for (const ObjectFrame& f : frames)
    for (int i = 0; i < 3; ++i) {
      b.lo[i] = std::min(b.lo[i], f.box.lo[i]);
      b.hi[i] = std::max(b.hi[i], f.box.hi[i]);
      b.floor = std::min(b.floor, f.box.floor);
    }
  return b;
}

ObjectFrames FindObjectFrames(const Toolpath& path) {
  ObjectFrames out;
  const int level = Fallback(path, out.warnings);
  // The object each move is attributed to: its label, else the one printed last before it.
  std::vector<int> frame_of_object(std::max<std::size_t>(path.objects.size(), 1), -1);
  // Per frame: the Z of its first layer (in file order: Cura prints the layer over a raft higher
  // than the next) and that layer's height.
  std::vector<std::pair<double, double>> first_layer;
  std::vector<int> object_of(path.moves.size(), -1);
  int last = -1;
  for (std::size_t k = 0; k < path.moves.size(); ++k) {
    const ToolpathMove& m = path.moves[k];
    if (m.object >= 0) last = m.object;
    object_of[k] = path.objects.empty() ? 0 : last;
    if (object_of[k] < 0 || !InFrame(m, level)) continue;
    int& f = frame_of_object[static_cast<std::size_t>(object_of[k])];
    if (f < 0) {
      f = static_cast<int>(out.frames.size());
      out.frames.push_back(
          {path.objects.empty() ? "" : path.objects[static_cast<std::size_t>(object_of[k])],
           Empty(), 0});
      first_layer.push_back({0.0, 0.0});
    }
    ObjectFrame& frame = out.frames[static_cast<std::size_t>(f)];
    Grow(frame.box, m);
    if (frame.moves++ == 0)
      first_layer[static_cast<std::size_t>(f)] = {m.to[2], LayerHeight(path, m)};
  }
  out.of_move.assign(path.moves.size(), -1);
  for (std::size_t k = 0; k < path.moves.size(); ++k)
    if (object_of[k] >= 0)
      out.of_move[k] =
          static_cast<std::int16_t>(frame_of_object[static_cast<std::size_t>(object_of[k])]);
  for (std::size_t f = 0; f < out.frames.size(); ++f)
    out.frames[f].box.floor =  // to 1 nm: heights are read as floats
        std::round((first_layer[f].first - first_layer[f].second) * 1e6) / 1e6;
  // Moves of objects without extrusion of their own, or before any object: the next frame's.
  std::int16_t next = 0;
  for (std::size_t k = path.moves.size(); k-- > 0;) {
    if (out.of_move[k] < 0) out.of_move[k] = next;
    next = out.of_move[k];
  }
  return out;
}

bool FrameNamed(const ObjectFrame& frame, const std::string& name) {
  std::string label = frame.name;
  if (label == name) return true;
  if (const auto id = label.rfind(" id:"); id != std::string::npos) label = label.substr(0, id);
  if (const auto slash = label.find_last_of("/\\"); slash != std::string::npos)
    label = label.substr(slash + 1);
  return !name.empty() && (label == name || Stem(label) == name);
}

std::vector<std::string> FrameColorSpecs(const ObjectFrames& frames,
                                         const std::vector<std::string>& entries) {
  std::string plain;
  std::vector<std::string> specs(frames.frames.size());
  for (const std::string& e : entries) {
    if (IsPlainSpec(e)) {
      if (!plain.empty())
        throw Error(fmt::format(
            "--color {}: a second colour source for every object (give others as NAME=SOURCE)", e));
      plain = e;
      continue;
    }
    // NAME=SOURCE, split at the first '=' that a source follows.
    std::size_t eq = e.find('=');
    while (eq != std::string::npos && !IsColorSourceSpec(e.substr(eq + 1)))
      eq = e.find('=', eq + 1);
    if (eq == std::string::npos || eq == 0)
      throw Error(fmt::format(
          "--color {}: not a colour source (gradient:, image:, mesh:, tool) or NAME=SOURCE", e));
    const std::string name = e.substr(0, eq);
    bool found = false;
    for (std::size_t f = 0; f < frames.frames.size(); ++f)
      if (FrameNamed(frames.frames[f], name)) {
        specs[f] = e.substr(eq + 1);
        found = true;
      }
    if (!found) {
      std::string names;
      for (const ObjectFrame& f : frames.frames)
        names += fmt::format("{}'{}'", names.empty() ? "" : ", ", f.name);
      throw Error(fmt::format("--color {}: no object named '{}' in the G-code (objects: {})", e,
                              name, names.empty() ? "none labelled" : names));
    }
  }
  for (std::size_t f = 0; f < specs.size(); ++f) {
    if (!specs[f].empty()) continue;
    if (plain.empty())
      throw Error(
          fmt::format("no colour source for object '{}': give --color SOURCE for every object, or "
                      "--color '{}=SOURCE'",
                      frames.frames[f].name, frames.frames[f].name));
    specs[f] = plain;
  }
  return specs;
}

}  // namespace fusedep
