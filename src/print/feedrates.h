// Feed-rate files: the command sequence as CSV (`step,row,col,` then one column per material,
// in path order), written exactly and read back with validation.
#pragma once
#include <filesystem>
#include <string>
#include <vector>

#include "color/mixture.h"
#include "print/path.h"
#include "util/files.h"

namespace fusedep {

struct FeedRates {
  int width = 0;
  int height = 0;
  std::vector<std::string> materials;  // column names after step,row,col
  Mixtures commands;                   // path order, one row per step
};

// CSV text. Values use the shortest form that reads back to the same double, so a simulation
// of the file repeats the one that produced it bit for bit.
std::string FeedRatesCsv(const Path& path, const Mixtures& commands,
                         const std::vector<std::string>& materials);

// The same text, handed to `sink` in pieces of about 1 MiB (for writing a large file without
// holding it in memory). Throws Error, before the first piece, as FeedRatesCsv does.
void WriteFeedRatesCsv(const Path& path, const Mixtures& commands,
                       const std::vector<std::string>& materials, const TextSink& sink);

// Parses and validates: the header names step,row,col and the materials; every row has that
// many fields, consecutive steps from 0, (row, col) equal to the serpentine path's pixel for
// that step, finite values >= 0 summing to 1 (within 1e-6), and exactly width x height rows,
// where the size comes from the largest row and column (or from `width`/`height` when > 0).
// Throws Error naming the file, the line and the problem.
FeedRates ParseFeedRates(const std::string& text, const std::string& origin, int width = 0,
                         int height = 0);
FeedRates LoadFeedRates(const std::filesystem::path& path, int width = 0, int height = 0);

}  // namespace fusedep
