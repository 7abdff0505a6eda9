// Fuzzes the nozzle test plate's layout file (what `calibrate render` and `calibrate fit` read)
// and, for an accepted layout, the plate's simulation and the rendered scan's size: each must
// accept or throw fusedep::Error with a one-line message, within the bounds (a layout cannot ask
// for more steps, points or pixels than the largest plate).
#include "calib/plate_render.h"
#include "fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fusedep::fuzz::InputFile(fusedep::fuzz::Bytes(data, size), "layout.json");
  fusedep::fuzz::OnlyOneLineErrors([&] {
    const fusedep::PlateLayout layout = fusedep::LoadPlateLayout(file.string());
    const fusedep::VolumeNozzle nozzle;  // the shipped guess: 8 and 5 mm^3
    const fusedep::PlateDeposit d = fusedep::SimulatePlate(layout, nozzle, 0.25);
    if (d.chamber.rows() > static_cast<std::size_t>(fusedep::kMaxVolumeSteps) + 1) __builtin_trap();
    (void)fusedep::RenderedScanGeometry(layout, fusedep::kMinScanDpi);
  });
  return 0;
}
