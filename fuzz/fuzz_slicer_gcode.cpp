// Fuzzes the slicer G-code reader (what `paint` reads) and, for accepted input, the painted
// G-code writer with a mix that changes every step: each must accept or throw fusedep::Error.
#include <cmath>
#include <numbers>

#include "fuzz/fuzz_support.h"
#include "paint/paint_writer.h"
#include "paint/resample.h"
#include "paint/toolpath.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes = fusedep::fuzz::Bytes(data, size);
  fusedep::fuzz::OnlyErrors([&] {
    const fusedep::Toolpath tp = fusedep::ReadToolpath(std::string(bytes));
    const double area = 0.25 * std::numbers::pi * 1.75 * 1.75;
    const auto cumulative = fusedep::CumulativeVolume(tp, area);
    const double dv = std::max(cumulative.back() / 64, 1e-3);
    const auto steps = static_cast<std::size_t>(std::max(1.0, std::ceil(cumulative.back() / dv)));
    fusedep::Mixtures u(steps, 2);
    for (std::size_t t = 0; t < steps; ++t) u.row(t)[t % 2] = 1.0;
    fusedep::PaintWriterOptions o;
    o.material_names = {"a", "b"};
    (void)fusedep::WritePaintedGcode(tp, cumulative, dv, u, o);
  });
  return 0;
}
