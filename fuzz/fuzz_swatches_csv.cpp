// Fuzzes the swatch CSV reader (RFC 4180 records, the header against the materials, the rows):
// accepted rows are what the fit expects, and an error is one line however odd the bytes are
// (a quoted line break, a NUL, a lone carriage return, binary data).
#include <cmath>

#include "calib/swatches_csv.h"
#include "fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const fusedep::Materials materials =
      fusedep::LoadMaterials(fusedep::DefaultMaterialsPath());
  const auto file = fusedep::fuzz::InputFile(fusedep::fuzz::Bytes(data, size), "SWATCHES.csv");
  fusedep::fuzz::OnlyOneLineErrors([&] {
    const fusedep::SwatchSet set = fusedep::LoadSwatchCsv(file, materials);
    for (const fusedep::Swatch& s : set.swatches) {  // what the reader promises the fit
      double sum = 0;
      for (double f : s.fractions) {
        if (!(f >= 0)) __builtin_trap();
        sum += f;
      }
      if (std::abs(sum - 1.0) > 1e-9) __builtin_trap();
      for (double v : s.lab)
        if (!std::isfinite(v)) __builtin_trap();
    }
  });
  return 0;
}
