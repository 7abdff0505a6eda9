// Fuzzes the slicer G-code reader (what `paint` reads) and, for accepted input, the painted
// G-code writer with a mix that changes every step: each must accept or throw fusedep::Error.
#include "fuzz/fuzz_paint.h"
#include "fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes = fusedep::fuzz::Bytes(data, size);
  fusedep::fuzz::OnlyOneLineErrors([&] {
    const fusedep::Toolpath tp = fusedep::ReadToolpath(std::string(bytes));
    (void)fusedep::fuzz::PaintAlternating(tp, 64);
  });
  return 0;
}
