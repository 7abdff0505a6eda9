// The loading steps the pipelines share.
#include "run/common.h"

#include <fmt/format.h>

#include "util/error.h"
#include "util/files.h"

namespace fusedep::run {

Materials LoadMaterialsOption(const CommonOptions& o) {
  return LoadMaterials(o.materials.empty() ? DefaultMaterialsPath()
                                           : std::filesystem::path(o.materials));
}

void CheckNozzle(const NozzleParams& nozzle, const Materials& materials) {
  try {
    Validate(nozzle, materials.size());
  } catch (const Error& e) {
    throw Error(fmt::format("nozzle options: {}", e.what()));
  }
}

GamutMap LoadGamut(const Materials& materials, const CommonOptions& o, const Callbacks& callbacks) {
  GamutOptions options;
  options.grid = o.lut_grid;
  const std::filesystem::path dir =
      o.cache_dir.empty() ? DefaultCacheDir() : std::filesystem::path(o.cache_dir);
  const double nodes = static_cast<double>(options.grid) * options.grid * options.grid;
  ProgressEvent event{"gamut table", "gamut table", 0, nodes, "nodes", "", false};
  bool building = false;
  auto progress = [&](double fraction) {
    if (!building) {
      callbacks.Message(fmt::format("Building the gamut table for {} (once per materials file)",
                                    materials.source));
      building = true;
    }
    event.done = fraction * nodes;
    callbacks.Progress(event);
  };
  GamutCacheInfo info;
  GamutMap map = GamutMap::LoadOrBuild(materials, options, dir, progress, &info);
  if (building) {
    event.finished = true;
    callbacks.Progress(event);
  }
  if (info.status == GamutCacheInfo::Status::kRebuiltInvalid)
    callbacks.Warning(
        fmt::format("ignored an invalid gamut table cache ({}); rebuilt it", info.note));
  else if (!info.note.empty())
    callbacks.Warning(info.note);
  return map;
}

Image LoadTargetImage(const std::string& path, int width) {
  Image img = LoadImage(path);
  if (width > 0) img = ResizeToWidth(img, width);
  return img;
}

std::filesystem::path DefaultPrinterPath() { return DataFile("printers/mixing-5.json"); }

std::filesystem::path PrinterPath(const std::string& value) {
  if (value.empty()) return DefaultPrinterPath();
  const bool bare = value.find('/') == std::string::npos && !value.ends_with(".json");
  if (bare && !std::filesystem::exists(value)) return DataFile("printers/" + value + ".json");
  return value;
}

}  // namespace fusedep::run
