// The firmware's reading of mix commands: Marlin's collector and virtual tools, RRF's tools
// (mix_reader.h).
#include "print/mix_reader.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>

#include "print/mix_command.h"
#include "util/error.h"

namespace fusedep {

namespace {

constexpr int kMaxRrfDrives = 64;

char Upper(char c) { return static_cast<char>(std::toupper(static_cast<unsigned char>(c))); }
bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r'; }

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

// The command part of a line: the ';' comment (outside RRF strings), a leading N<number> and a
// trailing *<checksum> dropped.
std::string_view CommandPart(std::string_view s) {
  bool quoted = false;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '"') quoted = !quoted;
    if (!quoted && (s[i] == ';' || s[i] == '*')) {
      s = s.substr(0, i);
      break;
    }
  }
  s = Trim(s);
  if (s.size() >= 2 && Upper(s[0]) == 'N' && std::isdigit(static_cast<unsigned char>(s[1]))) {
    std::size_t i = 1;
    while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i;
    s = Trim(s.substr(i));
  }
  return s;
}

// Splits a command part into its letter (G M T, upper case), code and the rest (the words).
// False for anything else: other letters, no number, a G29.1-style code.
bool SplitCommand(std::string_view s, char* letter, int* code, std::string_view* rest) {
  if (s.empty()) return false;
  *letter = Upper(s[0]);
  if (*letter != 'G' && *letter != 'M' && *letter != 'T') return false;
  std::size_t i = 1;
  if (*letter == 'T' && i < s.size() && s[i] == '-') ++i;
  while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i;
  if (i == 1 || (i == 2 && s[1] == '-')) return false;
  if (i < s.size() && s[i] == '.') return false;
  const auto [p, ec] = std::from_chars(s.data() + 1, s.data() + i, *code);
  if (ec != std::errc()) return false;
  *rest = s.substr(i);
  return true;
}

bool IsMarlinMixLetter(char c) {
  return std::string_view(kMarlinMixLetters).find(c) != std::string_view::npos;
}

}  // namespace

std::string MixCommandNames(unsigned kinds) {
  static constexpr std::pair<unsigned, const char*> kNames[] = {
      {kMixM163, "M163"}, {kMixM164, "M164"}, {kMixM165, "M165"}, {kMixG1, "G1 factors"},
      {kMixT, "T"},       {kMixM563, "M563"}, {kMixM567, "M567"}};
  std::string out;
  for (const auto& [bit, name] : kNames)
    if (kinds & bit) out += (out.empty() ? "" : ", ") + std::string(name);
  return out;
}

std::optional<GcodeFlavor> DetectMixFlavor(std::string_view text) {
  bool marlin = false;
  std::size_t start = 0;
  while (start < text.size()) {
    std::size_t nl = text.find('\n', start);
    if (nl == std::string_view::npos) nl = text.size();
    char letter = 0;
    int code = 0;
    std::string_view rest;
    if (SplitCommand(CommandPart(text.substr(start, nl - start)), &letter, &code, &rest)) {
      if (letter == 'M' && (code == 563 || code == 567)) return GcodeFlavor::kRrf;
      if (letter == 'M' && code >= 163 && code <= 165) marlin = true;
      if (letter == 'G' && code <= 1 && !marlin)
        for (std::size_t i = 0; i < rest.size(); ++i) {
          const char c = Upper(rest[i]);
          const bool word_start = i == 0 || !std::isalpha(static_cast<unsigned char>(rest[i - 1]));
          if (word_start && c >= 'A' && c <= 'D' && i + 1 < rest.size() &&
              (std::isdigit(static_cast<unsigned char>(rest[i + 1])) || rest[i + 1] == '.'))
            marlin = true;
        }
    }
    start = nl + 1;
  }
  if (marlin) return GcodeFlavor::kMarlin;
  return std::nullopt;
}

MixInterpreter::MixInterpreter(const MixReaderOptions& options) : options_(options) {
  const bool rrf = options.flavor == GcodeFlavor::kRrf;
  const int max_channels = rrf ? kMaxRrfDrives : kMaxMarlinChannels;
  if (options.channels < 1 || options.channels > max_channels)
    throw Error(fmt::format("mix reader: {} materials, but {} takes 1 to {}", options.channels,
                            rrf ? "RepRapFirmware" : "a Marlin mixing extruder", max_channels));
  if (rrf && (options.rrf_tool < 0 || options.rrf_tool >= kMaxRrfTools))
    throw Error(fmt::format("mix reader: RepRapFirmware tool {} not in [0, {})", options.rrf_tool,
                            kMaxRrfTools));
  const auto n = static_cast<std::size_t>(options.channels);
  collector_.assign(n, 0.0);
  mix_.assign(n, 0.0);
  if (rrf) {
    tools_.resize(kMaxRrfTools);
    selected_.assign(kMaxRrfTools, false);
    Tool& t = tools_[static_cast<std::size_t>(options.rrf_tool)];
    t.defined = true;
    for (int d = 0; d < options.channels; ++d) t.drives.push_back(d);
    active_ = options.rrf_tool;
  } else {
    tools_.resize(kMarlinVirtualTools);
    selected_.assign(kMarlinVirtualTools, false);
    for (std::size_t k = 0; k < n && k < tools_.size(); ++k) {
      tools_[k].defined = tools_[k].has_mix = true;  // Marlin's boot tools: the pure inputs
      tools_[k].ratios.assign(n, 0.0);
      tools_[k].ratios[k] = 1.0;
    }
    active_ = 0;
  }
}

int MixInterpreter::tools_selected() const {
  return static_cast<int>(std::count(selected_.begin(), selected_.end(), true));
}

const MixInterpreter::Word* MixInterpreter::Find(char letter) const {
  for (const Word& w : words_)
    if (w.letter == letter) return &w;
  return nullptr;
}

double MixInterpreter::Number(const Word& w, std::int64_t line) const {
  std::string_view s = w.value;
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  double v = 0;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (s.empty() || ec != std::errc() || p != s.data() + s.size() || !std::isfinite(v))
    throw Error(fmt::format("G-code line {}: {} word '{}' is not a finite number", line, w.letter,
                            w.value));
  return v;
}

int MixInterpreter::Integer(const Word& w, std::int64_t line, int lo, int hi,
                            const char* what) const {
  const double v = Number(w, line);
  if (v != std::floor(v) || v < lo || v > hi)
    throw Error(fmt::format("G-code line {}: {}{} is not a {} in [{}, {}]", line, w.letter, w.value,
                            what, lo, hi));
  return static_cast<int>(v);
}

std::vector<double> MixInterpreter::List(const Word& w, std::int64_t line) const {
  std::vector<double> out;
  std::size_t start = 0;
  while (start <= w.value.size()) {
    std::size_t colon = w.value.find(':', start);
    if (colon == std::string_view::npos) colon = w.value.size();
    out.push_back(Number({w.letter, w.value.substr(start, colon - start)}, line));
    start = colon + 1;
  }
  return out;
}

void MixInterpreter::Feed(std::string_view text, std::int64_t line) {
  char letter = 0;
  int code = 0;
  std::string_view rest;
  if (!SplitCommand(CommandPart(text), &letter, &code, &rest)) return;
  const bool rrf = options_.flavor == GcodeFlavor::kRrf;
  if (letter == 'G' && (code > 1 || rrf)) return;  // only Marlin's G0/G1 carry mixes
  if (letter == 'M' && !(code >= 163 && code <= 166) && code != 563 && code != 567) return;
  words_.clear();
  for (std::size_t i = 0; i < rest.size();) {
    const char c = rest[i];
    if (c == '"') {  // an RRF string: skipped
      const auto close = rest.find('"', i + 1);
      i = close == std::string_view::npos ? rest.size() : close + 1;
      continue;
    }
    if (!std::isalpha(static_cast<unsigned char>(c))) {
      ++i;
      continue;
    }
    std::size_t j = i + 1;
    while (j < rest.size() &&
           (std::isdigit(static_cast<unsigned char>(rest[j])) || rest[j] == '.' || rest[j] == '-' ||
            rest[j] == '+' || rest[j] == ':'))
      ++j;
    if (j == i + 1)  // no number: the letters that follow are the word's (bad) value, "Pnan"
      while (j < rest.size() && std::isalnum(static_cast<unsigned char>(rest[j]))) ++j;
    words_.push_back({Upper(c), rest.substr(i + 1, j - i - 1)});
    i = j;
  }
  if (letter == 'T') {
    seen_ |= kMixT;
    ++mix_lines_;
    Select(code, line);
  } else if (rrf && letter == 'M' && code >= 163 && code <= 166) {
    throw Error(fmt::format(
        "G-code line {}: M{} is Marlin's, but the file is read as RepRapFirmware (it holds M563 "
        "or M567, or the flavour says so)",
        line, code));
  } else if (!rrf && letter == 'M' && (code == 563 || code == 567)) {
    throw Error(fmt::format(
        "G-code line {}: M{} is RepRapFirmware's, but the file is read as Marlin (it holds "
        "Marlin mix commands, or the flavour says so)",
        line, code));
  } else if (rrf) {
    Rrf(code, line);
  } else {
    Marlin(letter, code, line);
  }
}

void MixInterpreter::Marlin(char letter, int code, std::int64_t line) {
  const int n = options_.channels;
  if (letter == 'G') {
    if (MarlinFactors(line)) {
      seen_ |= kMixG1;
      ++mix_lines_;
    }
  } else if (code == 163) {
    seen_ |= kMixM163;
    ++mix_lines_;
    const Word* s = Find('S');
    const Word* p = Find('P');
    if (!s || !p)
      throw Error(fmt::format("G-code line {}: M163 needs S<channel> and P<factor>", line));
    const int k = Integer(*s, line, 0, n - 1, "channel");
    const double w = Number(*p, line);
    if (w < 0) throw Error(fmt::format("G-code line {}: M163 factor P{} is negative", line, w));
    collector_[static_cast<std::size_t>(k)] = w;
  } else if (code == 164) {
    seen_ |= kMixM164;
    ++mix_lines_;
    const Word* s = Find('S');
    const int tool = s ? Integer(*s, line, 0, kMarlinVirtualTools - 1, "virtual tool") : active_;
    MarlinCommit(tool, collector_, line);
  } else if (code == 165) {
    if (MarlinFactors(line)) {
      seen_ |= kMixM165;
      ++mix_lines_;
    }
  } else if (code == 166) {
    const Word* s = Find('S');
    if (s && Number(*s, line) != 0)
      throw Error(fmt::format(
          "G-code line {}: M166 turns on a gradient mix, which fusedep does not model", line));
  }
}

bool MixInterpreter::MarlinFactors(std::int64_t line) {
  const int n = options_.channels;
  bool any = false;
  for (const Word& w : words_) {
    if (!IsMarlinMixLetter(w.letter)) continue;
    const auto k = std::string_view(kMarlinMixLetters).find(w.letter);
    if (static_cast<int>(k) >= n)
      throw Error(fmt::format(
          "G-code line {}: mix factor {} names channel {}, but the materials have {} (letters {})",
          line, w.letter, k + 1, n, std::string_view(kMarlinMixLetters).substr(0, n)));
    if (!any) std::fill(collector_.begin(), collector_.end(), 0.0);
    any = true;
    const double v = Number(w, line);
    if (v < 0)
      throw Error(fmt::format("G-code line {}: mix factor {}{} is negative", line, w.letter, v));
    collector_[k] = v;
  }
  if (any) MarlinCommit(active_, collector_, line);
  return any;
}

void MixInterpreter::MarlinCommit(int tool, const std::vector<double>& collector,
                                  std::int64_t line) {
  double sum = 0;
  for (double v : collector) sum += v;
  if (!(sum > 0))
    throw Error(fmt::format(
        "G-code line {}: the mix is all zeros (set factors with M163 S<channel> P<factor>)", line));
  Tool& t = tools_[static_cast<std::size_t>(tool)];
  t.defined = t.has_mix = true;
  t.ratios.resize(collector.size());
  for (std::size_t i = 0; i < collector.size(); ++i) t.ratios[i] = collector[i] / sum;
  if (tool == active_) {
    started_ = true;
    Refresh();
  }
}

void MixInterpreter::Rrf(int code, std::int64_t line) {
  const int n = options_.channels;
  const Word* p = Find('P');
  if (!p && code == 563) return;  // M563 without P reports the tools; it changes nothing
  if (!p) throw Error(fmt::format("G-code line {}: M{} needs P<tool>", line, code));
  const int tool = Integer(*p, line, 0, kMaxRrfTools - 1, "tool number");
  Tool& t = tools_[static_cast<std::size_t>(tool)];
  ++mix_lines_;
  if (code == 563) {
    seen_ |= kMixM563;
    const Word* d = Find('D');
    if (!d) return;  // reports the tool; changes nothing
    if (d->value == "-1") {
      t = Tool{};
      if (tool == active_) active_ = -1;
      Refresh();
      return;
    }
    std::vector<int> drives;
    for (double v : List(*d, line)) {
      if (v != std::floor(v) || v < 0 || v >= n)
        throw Error(
            fmt::format("G-code line {}: M563 drive {} is not one of the materials' drives 0 to {}",
                        line, v, n - 1));
      if (std::find(drives.begin(), drives.end(), static_cast<int>(v)) != drives.end())
        throw Error(fmt::format("G-code line {}: M563 names drive {} twice", line, v));
      drives.push_back(static_cast<int>(v));
    }
    t = Tool{true, true, drives, std::vector<double>(drives.size(), 0.0)};
    t.ratios[0] = 1.0;  // RRF's mix of a new tool: its first drive only
    if (tool == active_) started_ = true;
  } else {  // M567
    seen_ |= kMixM567;
    if (!t.defined)
      throw Error(fmt::format(
          "G-code line {}: M567 P{} sets the mix of tool {}, which is not defined (M563 P{} "
          "D<drives> first; tool {} is taken as defined in config.g)",
          line, tool, tool, tool, options_.rrf_tool));
    const Word* e = Find('E');
    if (!e) throw Error(fmt::format("G-code line {}: M567 needs E<ratio:ratio:..>", line));
    const std::vector<double> r = List(*e, line);
    if (r.size() != t.drives.size())
      throw Error(fmt::format("G-code line {}: M567 gives {} ratios for tool {}'s {} drives", line,
                              r.size(), tool, t.drives.size()));
    double sum = 0;
    for (double v : r) {
      if (v < 0) throw Error(fmt::format("G-code line {}: M567 ratio {} is negative", line, v));
      sum += v;
    }
    if (!(sum > 0)) throw Error(fmt::format("G-code line {}: M567 ratios are all zero", line));
    t.ratios = r;
    t.has_mix = true;
    if (tool == active_) started_ = true;
  }
  Refresh();
}

void MixInterpreter::Select(int tool, std::int64_t line) {
  const bool rrf = options_.flavor == GcodeFlavor::kRrf;
  const int count = rrf ? kMaxRrfTools : kMarlinVirtualTools;
  if (rrf && tool == -1) {
    active_ = -1;
    Refresh();
    return;
  }
  if (tool < 0 || tool >= count)
    throw Error(fmt::format("G-code line {}: T{} is not a tool (0 to {}{})", line, tool, count - 1,
                            rrf ? "" : ": Marlin's default MIXING_VIRTUAL_TOOLS"));
  if (!tools_[static_cast<std::size_t>(tool)].defined)
    throw Error(rrf ? fmt::format("G-code line {}: T{} selects tool {}, which is not defined "
                                  "(M563 P{} D<drives> first; tool {} is taken as defined in "
                                  "config.g)",
                                  line, tool, tool, tool, options_.rrf_tool)
                    : fmt::format("G-code line {}: T{} selects virtual tool {}, which the file "
                                  "never defines (M163 S<channel> P<factor> lines, then M164 S{})",
                                  line, tool, tool, tool));
  selected_[static_cast<std::size_t>(tool)] = true;
  active_ = tool;
  started_ = true;
  Refresh();
}

void MixInterpreter::Refresh() {
  const bool had = has_mix_;
  const std::vector<double> before = mix_;
  const double flow_before = flow_;
  const Tool* t = active_ >= 0 ? &tools_[static_cast<std::size_t>(active_)] : nullptr;
  has_mix_ = started_ && t && t->defined && t->has_mix;
  flow_ = 1;
  if (has_mix_ && options_.flavor == GcodeFlavor::kRrf) {
    std::fill(mix_.begin(), mix_.end(), 0.0);
    double sum = 0;
    for (std::size_t j = 0; j < t->drives.size(); ++j) {
      mix_[static_cast<std::size_t>(t->drives[j])] += t->ratios[j];
      sum += t->ratios[j];
    }
    for (double& v : mix_) v /= sum;
    flow_ = std::abs(sum - 1) <= 1e-9 ? 1.0 : sum;
  } else if (has_mix_) {
    mix_ = t->ratios;
  }
  if (had != has_mix_ || before != mix_ || flow_before != flow_) ++revision_;
}

void MixInterpreter::CheckExtrusion(std::int64_t line) const {
  if (options_.flavor == GcodeFlavor::kRrf && active_ < 0)
    throw Error(fmt::format(
        "G-code line {}: an extruding move with no tool selected (RepRapFirmware refuses it)",
        line));
}

}  // namespace fusedep
