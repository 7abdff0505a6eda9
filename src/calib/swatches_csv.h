// The measured swatches of a colour calibration: SWATCHES.csv, its reading and its template.
//
// Format (RFC 4180 CSV: comma-separated, fields may be double-quoted with "" for a quote inside,
// lines end in LF or CRLF, a UTF-8 byte-order mark at the start is skipped, blank lines are
// skipped):
//
//   L,a,b,<material>,<material>,...
//   57.1,-28.3,-31.0,1,0,0,...
//
// The first three columns are the swatch's measured CIELAB (D65, 2 deg observer), then one
// column per material, named exactly as in the materials file, holding the swatch's mixture
// fractions. The material columns may be any subset of the file's materials, in any order;
// materials without a column have fraction 0 in every swatch. Each row is one swatch.
//
// Checks (each error names the file, the data row (1 = the first below the header), its line
// and the column): the header must start L,a,b and name each material once, every name known to
// the materials file; every row has exactly the header's number of fields; every field is a
// finite decimal number (surrounding spaces allowed); L* lies in [0, 100] and a*, b* in
// [-kMaxLabAb, kMaxLabAb]; fractions are >= 0 and sum to 1 within kFractionSumTolerance (they
// are then divided by their sum). A template (L, a, b empty) is refused for fitting, with a hint.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "color/color_space.h"
#include "color/materials.h"

namespace fusedep {

inline constexpr double kFractionSumTolerance = 1e-3;  // |sum of a row's fractions - 1|
inline constexpr double kMaxLabAb = 200.0;             // |a*|, |b*|: beyond any surface colour
inline constexpr std::size_t kMaxSwatches = 100000;

// One CSV record: its fields (unquoted) and the line it starts on (1-based).
struct CsvRecord {
  std::vector<std::string> fields;
  int line = 0;
};

// Splits CSV text into records as RFC 4180 describes (see above). Throws Error naming `origin`
// and the line for a quote that is never closed or text after a closing quote.
std::vector<CsvRecord> ParseCsvRecords(std::string_view text, const std::string& origin);

// A field as CSV writes it: quoted (with "" for ") when it holds a comma, quote or line break.
std::string CsvField(std::string_view field);

struct Swatch {
  color::Vec3<double> lab{};      // measured CIELAB
  std::vector<double> fractions;  // one per material of the materials file, in its order
  int row = 0, line = 0;          // data row (1-based) and line of the file
};

struct SwatchSet {
  std::string source;
  std::uint64_t hash = 0;            // FNV-1a 64 of the file's bytes (util/files.h)
  std::vector<std::string> columns;  // the material columns, as in the header
  std::vector<int> column_material;  // each column's index in the materials file
  std::vector<CsvRecord> records;    // the data rows as read (for predictions.csv)
  std::vector<std::string> header;
  std::vector<Swatch> swatches;
};

// Reads SWATCHES.csv against `materials` (checks above); throws Error naming the row and column.
SwatchSet ParseSwatchCsv(std::string_view text, const std::string& origin,
                         const Materials& materials);
SwatchSet LoadSwatchCsv(const std::filesystem::path& path, const Materials& materials);

// The template: the header, then one row per mixture (fractions in `names`' order), L,a,b empty.
std::string SwatchCsvTemplate(const std::vector<std::string>& names,
                              const std::vector<std::vector<double>>& mixtures);

}  // namespace fusedep
