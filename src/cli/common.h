// Options and steps the fusedep subcommands share: materials, gamut table, threads, images.
#pragma once
#include <CLI/CLI.hpp>
#include <string>

#include "color/gamut.h"
#include "color/materials.h"
#include "image/image.h"
#include "print/nozzle.h"

namespace fusedep::cli {

struct CommonOptions {
  std::string materials;  // empty: the default materials file
  std::string cache_dir;  // empty: DefaultCacheDir()
  int threads = 0;        // 0: all cores
  int lut_grid = GamutOptions{}.grid;
};

// Adds --materials, --cache-dir, --threads and --lut-grid to a subcommand.
void AddCommonOptions(CLI::App* cmd, CommonOptions& options);

// Adds --xi, --delay and --default-mixture (the nozzle model, DESIGN.md eq. 2).
void AddNozzleOptions(CLI::App* cmd, NozzleParams& nozzle);
// Validates the nozzle options against the materials (Error naming the bad option).
void CheckNozzle(const NozzleParams& nozzle, const Materials& materials);

// Sets the worker thread count for OpenMP (and, where linked, LibTorch) from --threads.
int ApplyThreads(int threads);

Materials LoadMaterialsOption(const CommonOptions& options);

// The gamut table for these materials: from the cache, or built with a progress bar.
GamutMap LoadGamut(const Materials& materials, const CommonOptions& options);

// Loads an image and, when width > 0, resizes it to that width.
Image LoadTargetImage(const std::string& path, int width);

// Registration of each subcommand (one file each).
void RegisterGamutCommand(CLI::App& app);
void RegisterSimulateCommand(CLI::App& app);

}  // namespace fusedep::cli
