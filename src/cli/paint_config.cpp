// The options file of `fusedep paint` (paint_config.h): one list of keys drives reading and the
// unknown-key error.
#include "cli/paint_config.h"

#include <fmt/format.h>

#include "paint/preview.h"
#include "print/printer.h"
#include "util/error.h"
#include "util/files.h"
#include "util/json.h"

namespace fusedep::cli {

namespace {

namespace fs = std::filesystem;

// A path from the file, relative to the file's folder.
std::string Resolved(const fs::path& base, const std::string& path) {
  if (path.empty() || fs::path(path).is_absolute()) return path;
  return (base / path).lexically_normal().string();
}

// A --printer value: a profile's name (no folder, not .json) stays a name; a file is resolved.
std::string PrinterValue(const fs::path& base, const std::string& value) {
  return LooksLikeName(value) ? value : Resolved(base, value);
}

// A colour source with its image or mesh file resolved ("NAME=image:FILE:VIEW" too).
std::string ResolvedSource(const fs::path& base, const std::string& entry) {
  for (const char* kind : {"image:", "mesh:"}) {
    const auto at = entry.find(kind);
    if (at == std::string::npos || (at > 0 && entry[at - 1] != '=')) continue;
    const auto file = at + std::string(kind).size();
    if (file < entry.size() && entry[file] != '/')
      return entry.substr(0, file) + (base / entry.substr(file)).lexically_normal().string();
  }
  return entry;
}

std::vector<std::string> Strings(const JsonField& f) {
  if (f.value().is_string()) return {f.String()};
  std::vector<std::string> out;
  for (std::size_t i = 0; i < f.size(); ++i) out.push_back(f[i].String());
  return out;
}

double NumberIn(const JsonField& f, double lo, double hi, bool open_lo) {
  const double v = f.Number();
  if (!(open_lo ? v > lo : v >= lo) || !(v <= hi))
    throw Error(fmt::format("{} must be in {}{}, {}]", f.name(), open_lo ? "(" : "[", lo, hi));
  return v;
}

struct Key {
  const char* key;     // in the file
  const char* option;  // on the command line
  std::function<void(const JsonField&, const fs::path& base, PaintArgs&)> read;
};

const std::vector<Key>& Keys() {
  using F = const JsonField&;
  using B = const fs::path&;
  static const std::vector<Key> keys = {
      {"color", "--color",
       [](F f, B b, PaintArgs& a) {
         a.color.clear();
         for (const std::string& s : Strings(f)) a.color.push_back(ResolvedSource(b, s));
       }},
      {"planner", "--planner", [](F f, B, PaintArgs& a) { a.planner = f.String(); }},
      {"compare", "--compare", [](F f, B, PaintArgs& a) { a.compare = f.String(); }},
      {"nozzle", "--nozzle", [](F f, B b, PaintArgs& a) { a.nozzle = Resolved(b, f.String()); }},
      {"printer", "--printer",
       [](F f, B b, PaintArgs& a) { a.printer = PrinterValue(b, f.String()); }},
      {"materials", "--materials",
       [](F f, B b, PaintArgs& a) { a.common.materials = Resolved(b, f.String()); }},
      {"flavor", "--flavor", [](F f, B, PaintArgs& a) { a.flavor = f.String(); }},
      {"marlin_mixing", "--marlin-mixing",
       [](F f, B, PaintArgs& a) { a.marlin_mixing = f.String(); }},
      {"no_start_purge", "--no-start-purge",
       [](F f, B, PaintArgs& a) { a.no_start_purge = f.Bool(); }},
      {"visibility", "--visibility", [](F f, B, PaintArgs& a) { a.visibility = Strings(f); }},
      {"step_volume", "--step-volume",
       [](F f, B, PaintArgs& a) { a.step_volume = NumberIn(f, 0, 1e6, true); }},
      {"merge_tolerance", "--merge-tolerance",
       [](F f, B, PaintArgs& a) { a.merge_tolerance = NumberIn(f, 0, 0.999, false); }},
      {"preview_size", "--preview-size",
       [](F f, B, PaintArgs& a) {
         a.preview_px = static_cast<int>(f.IntegerIn(kMinPreviewPanel, kMaxPreviewPanel));
       }},
      {"output", "--output", [](F f, B b, PaintArgs& a) { a.output = Resolved(b, f.String()); }},
      {"backup", "--backup", [](F f, B, PaintArgs& a) { a.backup = f.Bool(); }},
      {"threads", "--threads",
       [](F f, B, PaintArgs& a) { a.common.threads = static_cast<int>(f.IntegerIn(0, 4096)); }},
      {"cache_dir", "--cache-dir",
       [](F f, B b, PaintArgs& a) { a.common.cache_dir = Resolved(b, f.String()); }},
  };
  return keys;
}

// The planner options a command line may give (cli/common.cpp, AddControllerOptions).
constexpr const char* kControllerOptions[] = {
    "--policy",           "--no-shield",      "--shield-chunk",
    "--shield-lookahead", "--delay-feedback", "--horizon",
    "--iterations",       "--tolerance",      "--solver"};

}  // namespace

void ApplyPaintConfig(const fs::path& file, const std::function<bool(const std::string&)>& given,
                      PaintArgs& args) {
  const std::string name = file.string();
  const nlohmann::json doc = ParseJson(ReadFile(file, kMaxJsonFileBytes), name);
  if (!doc.is_object())
    throw Error(fmt::format("{}: the options file must be a JSON object", name));
  const JsonField root(doc, name);
  const fs::path base = file.parent_path();
  for (const auto& [key, value] : doc.items()) {
    (void)value;
    if (key == "controller") continue;
    const auto& keys = Keys();
    const auto it =
        std::find_if(keys.begin(), keys.end(), [&](const Key& k) { return k.key == key; });
    if (it == keys.end()) {
      std::string valid = "controller";
      for (const Key& k : keys) valid += fmt::format(", {}", k.key);
      throw Error(fmt::format("{}: unknown key \"{}\" (valid: {})", name, key, valid));
    }
    if (!given(it->option)) it->read(root[key], base, args);
  }
  if (doc.contains("controller")) {
    bool any = false;
    for (const char* o : kControllerOptions) any = any || given(o);
    if (!any) {
      try {
        args.controller_options = ControllerOptionsFromJson(doc["controller"]);
      } catch (const Error& e) {
        throw Error(fmt::format("{}: \"controller\": {}", name, e.what()));
      }
    }
  }
}

}  // namespace fusedep::cli
