// The slicer G-code interpreter: words, modes, markers, retractions (toolpath.h).
#include "paint/toolpath.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>

#include "paint/slicer_markers.h"
#include "print/printer.h"
#include "util/error.h"
#include "util/files.h"
#include "util/text.h"

namespace fusedep {

namespace {

struct FeatureAlias {
  const char* name;
  Feature feature;
};

// Each slicer's marker names (PrusaSlicer 2.5 ExtrusionEntity roles, OrcaSlicer's, Cura's).
constexpr FeatureAlias kAliases[] = {
    {"External perimeter", Feature::kExternalPerimeter},
    {"Outer wall", Feature::kExternalPerimeter},
    {"WALL-OUTER", Feature::kExternalPerimeter},
    {"Overhang perimeter", Feature::kOverhangPerimeter},
    {"Overhang wall", Feature::kOverhangPerimeter},
    {"Perimeter", Feature::kPerimeter},
    {"Inner wall", Feature::kPerimeter},
    {"WALL-INNER", Feature::kPerimeter},
    {"Top solid infill", Feature::kTopSolid},
    {"Top surface", Feature::kTopSolid},
    {"SKIN", Feature::kTopSolid},
    {"Bottom surface", Feature::kBottomSolid},
    {"Solid infill", Feature::kSolidInfill},
    {"Internal solid infill", Feature::kSolidInfill},
    {"Internal infill", Feature::kInfill},
    {"Sparse infill", Feature::kInfill},
    {"FILL", Feature::kInfill},
    {"Bridge infill", Feature::kBridge},
    {"Bridge", Feature::kBridge},
    {"Internal Bridge", Feature::kBridge},
    {"Gap fill", Feature::kGapFill},
    {"Gap infill", Feature::kGapFill},
    {"Skirt/Brim", Feature::kSkirt},
    {"Skirt", Feature::kSkirt},
    {"Brim", Feature::kSkirt},
    {"SKIRT", Feature::kSkirt},
    {"Support material", Feature::kSupport},
    {"Support", Feature::kSupport},
    {"SUPPORT", Feature::kSupport},
    {"Support material interface", Feature::kSupportInterface},
    {"Support interface", Feature::kSupportInterface},
    {"SUPPORT-INTERFACE", Feature::kSupportInterface},
    {"Wipe tower", Feature::kWipeTower},
    {"Prime tower", Feature::kWipeTower},
    {"PRIME-TOWER", Feature::kWipeTower},
    {"Custom", Feature::kCustom},
};

constexpr const char* kFeatureNames[] = {"unknown",
                                         "external_perimeter",
                                         "overhang_perimeter",
                                         "perimeter",
                                         "top_solid",
                                         "bottom_solid",
                                         "solid_infill",
                                         "infill",
                                         "bridge",
                                         "gap_fill",
                                         "skirt",
                                         "support",
                                         "support_interface",
                                         "wipe_tower",
                                         "custom"};
static_assert(std::size(kFeatureNames) == static_cast<std::size_t>(Feature::kCount));

bool EqualNoCase(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(a[i])) !=
        std::tolower(static_cast<unsigned char>(b[i])))
      return false;
  return true;
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  return s;
}

// The rest of `s` after `prefix`, if s starts with it.
bool After(std::string_view s, std::string_view prefix, std::string_view* rest) {
  if (s.substr(0, prefix.size()) != prefix) return false;
  *rest = Trim(s.substr(prefix.size()));
  return true;
}

// A word's number (toolpath.h, "Number grammar"): [+-] then digits with at most one decimal
// point, at least one digit; `decimals` gets the digits after the point. No exponent (fixed
// format), no nan or inf, nothing after it.
bool ParseNumber(std::string_view s, double* value, int* decimals) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty() || s.front() == '+') return false;
  const auto [ptr, ec] =
      std::from_chars(s.data(), s.data() + s.size(), *value, std::chars_format::fixed);
  if (ec != std::errc() || ptr != s.data() + s.size() || !std::isfinite(*value)) return false;
  const auto dot = s.find('.');
  *decimals = dot == std::string_view::npos ? 0 : static_cast<int>(s.size() - dot - 1);
  return true;
}

bool IsNumberChar(char c) {
  return std::isdigit(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '+';
}

// The word starting at words[i] up to the next space (for messages).
std::string_view WordAt(std::string_view words, std::size_t i) {
  const auto end = words.find_first_of(" \t", i);
  return words.substr(i, end == std::string_view::npos ? std::string_view::npos : end - i);
}

// The index of axis letter X Y Z E (any case) in X Y Z E order, or -1.
int AxisIndex(char c) {
  switch (std::toupper(static_cast<unsigned char>(c))) {
    case 'X':
      return 0;
    case 'Y':
      return 1;
    case 'Z':
      return 2;
    case 'E':
      return 3;
    default:
      return -1;
  }
}

}  // namespace

const char* FeatureName(Feature f) { return kFeatureNames[static_cast<int>(f)]; }

Feature FeatureOf(std::string_view slicer_name) {
  slicer_name = Trim(slicer_name);
  for (const FeatureAlias& a : kAliases)
    if (EqualNoCase(slicer_name, a.name)) return a.feature;
  return Feature::kUnknown;
}

GcodeInterpreter::GcodeInterpreter(MoveFn on_move) : on_move_(std::move(on_move)) {}

void GcodeInterpreter::Comment(std::string_view c) {
  std::string_view rest;
  auto number = [&](std::string_view what, double most) {
    double v = 0;
    int d = 0;
    if (!ParseNumber(rest, &v, &d) || v < 0 || v > most)
      throw Error(
          fmt::format("G-code line {}: {} marker with a bad value '{}' (a number from 0 to "
                      "{:g} mm)",
                      line_, what, Printable(rest), most));
    return v;
  };
  if (c == ";LAYER_CHANGE" || c == "; CHANGE_LAYER" || c.starts_with(";LAYER:")) {
    ++layer_;
    layer_z_.push_back(std::nan(""));
  } else if (After(c, ";TYPE:", &rest) || After(c, "; FEATURE:", &rest)) {
    feature_ = FeatureOf(rest);
  } else if (After(c, ";WIDTH:", &rest) || After(c, "; LINE_WIDTH:", &rest)) {
    width_ = static_cast<float>(number("width", kMaxBeadSize));
  } else if (After(c, ";HEIGHT:", &rest) || After(c, "; LAYER_HEIGHT:", &rest)) {
    height_ = static_cast<float>(number("height", kMaxBeadSize));
  } else if (After(c, ";Z:", &rest)) {
    const double z = number("Z", kMaxCoordinate);
    if (layer_ >= 0) layer_z_.back() = z;
  }
}

void GcodeInterpreter::Object(std::string_view line) {
  const ObjectMarker m = ObjectMarkerOf(line);
  if (m.kind == ObjectMarker::kNone) return;
  const auto family = static_cast<unsigned char>(m.family);
  if (family_ != 0 && family_ != family) return;  // a second family labels the same objects
  if (m.kind == ObjectMarker::kName) {  // M486 A<name>: the name of the object last started
    if (m486_ >= 0) {
      if (m486_names_.size() <= static_cast<std::size_t>(m486_)) m486_names_.resize(m486_ + 1);
      m486_names_[static_cast<std::size_t>(m486_)] = std::string(m.name);
    }
    return;
  }
  if (m.kind == ObjectMarker::kStop) {
    object_ = -1;
    return;
  }
  family_ = family;
  std::string name(m.name);
  if (m.family == MarkerFamily::kM486) {
    m486_ = std::stoi(name.substr(0, 6));
    if (static_cast<std::size_t>(m486_) < m486_names_.size() &&
        !m486_names_[static_cast<std::size_t>(m486_)].empty())
      name = m486_names_[static_cast<std::size_t>(m486_)];
  }
  const auto it = std::find(objects_.begin(), objects_.end(), name);
  object_ = static_cast<int>(it - objects_.begin());
  if (it == objects_.end()) {
    if (objects_.size() >= 32767)
      throw Error(fmt::format("G-code line {}: more than 32767 labelled objects", line_));
    objects_.push_back(std::move(name));
  }
}

void GcodeInterpreter::Tool(std::string_view line) {
  if (const int t = ToolChangeOf(line); t >= 0) {
    if (t >= kMaxTools) return;  // not a tool of the plate (e.g. a firmware's unload code)
    ToolLine tl;
    tl.line = line_ - 1;
    tl.kind = ToolLine::kChange;
    tl.tool = t;
    tl.active = tool_;
    tl.balance =
        retracted_[static_cast<std::size_t>(tool_)] - retracted_[static_cast<std::size_t>(t)];
    tl.e_position = pos_[3];
    tl.relative_e = relative_e_;
    tool_lines_.push_back(tl);
    tool_ = t;
    return;
  }
  const ToolWord w = TemperatureToolWord(line);
  if (w.tool < 0 || w.tool >= kMaxTools) return;
  ToolLine tl;
  tl.line = line_ - 1;
  tl.kind = ToolLine::kTemperature;
  tl.tool = w.tool;
  tl.active = tool_;
  tl.e_position = pos_[3];
  tl.word_begin =
      static_cast<std::uint16_t>(w.begin + static_cast<std::size_t>(line.data() - raw_line_));
  tl.word_end =
      static_cast<std::uint16_t>(w.end + static_cast<std::size_t>(line.data() - raw_line_));
  tool_lines_.push_back(tl);
}

void GcodeInterpreter::Home(std::string_view words) {
  bool named = false;
  for (char c : words) {
    if (c == ';') break;
    const int axis = AxisIndex(c);
    if (axis == 0 || axis == 1) xy_known_[static_cast<std::size_t>(axis)] = false;
    named = named || (axis >= 0 && axis <= 2);
  }
  if (!named) xy_known_ = {false, false};
}

void GcodeInterpreter::MixedMode(std::int64_t line) const {
  throw Error(fmt::format(
      "G-code line {}: mixed extrusion mode (extruding moves under both M82 and M83); slice "
      "with one mode throughout",
      line));
}

void GcodeInterpreter::Finish() const {
  if (layer_ < 0 && mixed_line_ > 0) MixedMode(mixed_line_);
}

void GcodeInterpreter::CheckRange(char letter, double v, int decimals) const {
  const bool e = letter == 'E' || letter == 'e';
  if (std::abs(v) > (e ? kMaxFilament : kMaxCoordinate))
    throw Error(fmt::format("G-code line {}: {} {} is out of range (at most {} mm)", line_, letter,
                            v, e ? kMaxFilament : kMaxCoordinate));
  if (e && decimals > kMaxEDecimals)
    throw Error(fmt::format("G-code line {}: E with {} decimals (at most {})", line_, decimals,
                            kMaxEDecimals));
}

void GcodeInterpreter::Move(std::string_view words, bool rapid) {
  (void)rapid;
  ToolpathMove m;
  m.line = line_ - 1;
  m.from = {pos_[0], pos_[1], pos_[2]};
  std::array<double, 4> next = pos_;
  const bool known_before = xy_known_[0] && xy_known_[1];
  int seen = 0;  // bits of the X Y Z E F words met
  std::size_t i = 0;
  while (i < words.size()) {
    const char letter = static_cast<char>(std::toupper(static_cast<unsigned char>(words[i])));
    if (letter == ' ' || letter == '\t') {
      ++i;
      continue;
    }
    std::size_t j = i + 1;
    while (j < words.size() && IsNumberChar(words[j])) ++j;
    if (j < words.size() && j > i + 1 && (words[j] == 'e' || words[j] == 'E'))
      throw Error(fmt::format(
          "G-code line {}: '{}' is ambiguous: firmware reads a number directly followed by E as "
          "two words (X1e3 is X1 E3), other readers as an exponent (X1000); write the E word "
          "after a space, and numbers without an exponent",
          line_, Printable(WordAt(words, i))));
    double v = 0;
    int decimals = 0;
    const std::string_view num = words.substr(i + 1, j - i - 1);
    const int axis = AxisIndex(letter);
    if (axis >= 0 || letter == 'F') {
      const int bit = axis >= 0 ? 1 << axis : 16;
      if (seen & bit)
        throw Error(fmt::format("G-code line {}: two {} words in one move", line_, letter));
      seen |= bit;
      if (!ParseNumber(num, &v, &decimals))
        throw Error(fmt::format("G-code line {}: {} word '{}' is not a finite number", line_,
                                letter, Printable(num)));
      CheckRange(letter, v, decimals);
      if (letter == 'F') {
        if (v <= 0) throw Error(fmt::format("G-code line {}: feed rate F{} <= 0", line_, v));
        feed_ = v;
        m.f_begin = static_cast<std::uint16_t>(num.data() - raw_line_);
        m.f_end = static_cast<std::uint16_t>(m.f_begin + num.size());
      } else if (letter == 'E') {
        if (!e_mode_set_)
          throw Error(fmt::format(
              "G-code line {}: E before any M82/M83 (unknown extrusion mode); the slicer's "
              "start code must set absolute (M82) or relative (M83) extrusion",
              line_));
        m.e = relative_e_ ? v : v - pos_[3];
        next[3] = relative_e_ ? pos_[3] + v : v;
        m.e_decimals = static_cast<std::int8_t>(std::min(decimals, 12));
        m.e_begin = static_cast<std::uint16_t>(num.data() - raw_line_);
        m.e_end = static_cast<std::uint16_t>(m.e_begin + num.size());
      } else {
        next[axis] = relative_xyz_ ? pos_[axis] + v : v;
        if (axis < 2 && !relative_xyz_) xy_known_[static_cast<std::size_t>(axis)] = true;
      }
    }
    i = j;
  }
  pos_ = next;
  m.to = {pos_[0], pos_[1], pos_[2]};
  m.feed = feed_;
  m.relative_e = relative_e_;
  m.layer = layer_;
  m.width = width_;
  m.height = height_;
  m.feature = feature_;
  m.xy_known = known_before && xy_known_[0] && xy_known_[1];
  m.tool = static_cast<std::int8_t>(tool_);
  m.object = static_cast<std::int16_t>(object_);
  if (m.feature == Feature::kSolidInfill && layer_ == 0) m.feature = Feature::kBottomSolid;
  double& retracted = retracted_[static_cast<std::size_t>(tool_)];
  if (m.e < 0) {
    retracted -= m.e;
  } else if (m.e > 0) {
    const double repaid = std::min(retracted, m.e);
    retracted -= repaid;
    m.deposit = m.e - repaid;
  }
  if (m.deposit > 0) {
    if (relative_xyz_)
      throw Error(fmt::format(
          "G-code line {}: an extruding move in relative positioning (G91); fusedep paint needs "
          "absolute X Y Z (G90) while extruding",
          line_));
    if (layer_ < 0) {  // start code: Cura primes under M82 before its M83 (see Finish)
      (relative_e_ ? start_relative_ : start_absolute_) = true;
      if (start_relative_ && start_absolute_ && mixed_line_ == 0) mixed_line_ = line_;
    } else {
      (relative_e_ ? extruded_relative_ : extruded_absolute_) = true;
      if (extruded_relative_ && extruded_absolute_) MixedMode(line_);
    }
    if (layer_ >= 0 && std::isnan(layer_z_.back())) layer_z_.back() = m.to[2];
  }
  on_move_(m);
}

void GcodeInterpreter::Feed(std::string_view line) {
  ++line_;
  raw_line_ = line.data();
  if (line_ > kMaxGcodeLines)
    throw Error(fmt::format("G-code: more than {} lines", kMaxGcodeLines));
  if (line.size() > kMaxGcodeLine)
    throw Error(fmt::format("G-code line {}: longer than {} bytes", line_, kMaxGcodeLine));
  line = Trim(line);
  if (line.empty()) return;
  if (line.front() == ';') {
    Comment(line);
    Object(line);
    return;
  }
  const auto cut = line.find_first_of(";*");
  const char first = static_cast<char>(std::toupper(static_cast<unsigned char>(line[0])));
  if (first == 'T' || first == 'M' || first == 'E') {
    Object(line);
    Tool(line);
  }
  if ((cut != std::string_view::npos && line[cut] == '*') ||
      (first == 'N' && line.size() >= 2 && std::isdigit(static_cast<unsigned char>(line[1]))))
    throw Error(fmt::format(
        "G-code line {}: a line number or checksum ('{}'): a printer host adds these when it "
        "sends a file, and painting would leave them wrong; paint the file the slicer wrote",
        line_, Printable(line)));
  line = Trim(line.substr(0, cut));
  std::size_t end = 1;
  while (end < line.size() && std::isdigit(static_cast<unsigned char>(line[end]))) ++end;
  const char letter =
      static_cast<char>(std::toupper(static_cast<unsigned char>(line.empty() ? ' ' : line[0])));
  if (letter != 'G' && letter != 'M') return;
  if (end < line.size() && line[end] == '.') return;  // G29.1 and the like: not ours
  int code = 0;
  const auto [code_end, code_ec] = std::from_chars(line.data() + 1, line.data() + end, code);
  if (end == 1)
    throw Error(fmt::format("G-code line {}: '{}': {} without a command number", line_,
                            Printable(WordAt(line, 0)), letter));
  if (code_ec != std::errc() || code_end != line.data() + end)
    throw Error(fmt::format("G-code line {}: '{}': the command number is out of range", line_,
                            Printable(WordAt(line, 0))));
  const std::string_view words = line.substr(end);
  if (letter == 'G') {
    if (code == 0 || code == 1) {
      Move(words, code == 0);
    } else if (code == 2 || code == 3) {
      throw Error(fmt::format(
          "G-code line {}: G{} arc; fusedep paint needs straight moves: turn arc fitting off in "
          "the slicer (PrusaSlicer: arc_fitting = disabled; OrcaSlicer: enable_arc_fitting = 0; "
          "Cura: remove the Arc Welder plugin's post-processing) and slice again",
          line_, code));
    } else if (code == 28) {
      Home(words);
    } else if (code == 20) {
      throw Error(fmt::format("G-code line {}: G20 (inches); slice in millimetres", line_));
    } else if (code == 90) {
      relative_xyz_ = false;
    } else if (code == 91) {
      relative_xyz_ = true;
    } else if (code == 92) {
      for (std::size_t i = 0; i < words.size(); ++i) {
        const int axis = AxisIndex(words[i]);
        if (axis < 0) continue;
        std::size_t j = i + 1;
        while (j < words.size() && words[j] != ' ' && words[j] != '\t') ++j;
        double v = 0;
        int d = 0;
        if (!ParseNumber(words.substr(i + 1, j - i - 1), &v, &d))
          throw Error(fmt::format("G-code line {}: G92 word '{}' is not a finite number", line_,
                                  Printable(words.substr(i, j - i))));
        CheckRange(words[i], v, d);
        pos_[static_cast<std::size_t>(axis)] = v;
        if (axis < 2) xy_known_[static_cast<std::size_t>(axis)] = true;
        i = j;
      }
    }
  } else if (code == 82 || code == 83) {
    relative_e_ = code == 83;
    e_mode_set_ = true;
  }
}

std::string_view Toolpath::Line(std::int64_t i) const {
  const auto a = line_start[static_cast<std::size_t>(i)];
  auto b = line_start[static_cast<std::size_t>(i) + 1] - 1;  // the '\n' (or the end)
  if (b > a && text[b - 1] == '\r') --b;
  return std::string_view(text).substr(a, b - a);
}

Toolpath ReadToolpath(std::string text, const FractionFn& progress) {
  Toolpath tp;
  tp.text = std::move(text);
  GcodeInterpreter in([&tp](const ToolpathMove& m) {
    if (static_cast<std::int64_t>(tp.moves.size()) >= kMaxToolpathMoves)
      throw Error(
          fmt::format("G-code line {}: more than {} moves (G0/G1); fusedep paints at most "
                      "that many",
                      m.line + 1, kMaxToolpathMoves));
    tp.moves.push_back(m);
  });
  std::size_t start = 0;
  const std::string_view all(tp.text);
  while (start <= all.size()) {
    if (start == all.size() && (all.empty() || all.back() == '\n')) break;
    std::size_t nl = all.find('\n', start);
    if (nl == std::string_view::npos) nl = all.size();
    tp.line_start.push_back(start);
    std::string_view line = all.substr(start, nl - start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    in.Feed(line);
    start = nl + 1;
    if (progress && (tp.line_start.size() & 0xffff) == 0)
      progress(static_cast<double>(start) / static_cast<double>(all.size()));
  }
  in.Finish();
  if (progress) progress(1.0);
  tp.line_start.push_back(start);  // where a next line would start
  tp.layer_z = in.layer_z();
  tp.objects = in.objects();
  tp.tool_lines = in.tool_lines();
  tp.relative_e = in.relative_e();
  return tp;
}

std::uint32_t Toolpath::ToolsUsed() const {
  std::uint32_t used = 0;
  for (const ToolpathMove& m : moves)
    if (m.deposit > 0) used |= 1u << static_cast<unsigned>(m.tool);
  return used;
}

Toolpath LoadToolpath(const std::string& path, const FractionFn& progress) {
  std::string text = ReadFile(path, kMaxGcodeBytes);
  try {
    return ReadToolpath(std::move(text), progress);
  } catch (const Error& e) {
    throw Error(fmt::format("{}: {}", path, e.what()));
  }
}

}  // namespace fusedep
