// Set-up shared by the benchmark programs: the default materials, their Kubelka-Munk model and
// gamut table, the benchmark photo, and peak-memory readings.
#pragma once
#include <omp.h>
#include <sys/resource.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "color/gamut.h"
#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "image/image.h"
#include "util/files.h"

namespace fusedep::bench {

inline constexpr double kMiB = 1024.0 * 1024.0;

inline const Materials& DefaultMaterials() {
  static const Materials m = LoadMaterials(DefaultMaterialsPath());
  return m;
}

inline const KubelkaMunk& DefaultKm() {
  static const KubelkaMunk km(DefaultMaterials());
  return km;
}

// The table for the default materials and options, from the usual cache (built there if absent,
// with `build_threads` OpenMP threads when above 0), loaded on the first call.
inline const GamutMap& DefaultGamut(int build_threads = 0) {
  static const GamutMap map = [build_threads] {
    if (build_threads > 0) omp_set_num_threads(build_threads);
    return GamutMap::LoadOrBuild(DefaultMaterials(), GamutOptions{}, DefaultCacheDir());
  }();
  return map;
}

// The benchmark photo: data/samples/astronaut.png, or the file FUSEDEP_BENCH_IMAGE names,
// resized to `width` px wide.
inline Image Photo(int width) {
  const char* env = std::getenv("FUSEDEP_BENCH_IMAGE");
  const std::filesystem::path file =
      env && *env ? std::filesystem::path(env) : DataFile("samples/astronaut.png");
  return ResizeToWidth(LoadImage(file), width);
}

// Peak resident set size in bytes: VmHWM of /proc/self/status (resettable), else ru_maxrss.
inline double PeakRssBytes() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) * 1024.0;  // kB
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) * 1024.0;
}

// The process's ru_maxrss in bytes (Linux reports kB).
inline double MaxRssBytes() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) * 1024.0;
}

// Resets VmHWM to the current RSS (Linux >= 4.0); returns false where that is not possible.
inline bool ResetPeakRss() {
  std::ofstream f("/proc/self/clear_refs");
  f << "5";
  f.flush();
  return static_cast<bool>(f);
}

}  // namespace fusedep::bench
