// Fuzzes the mix-command reader (what `score` reads): each line through the interpreter of both
// firmwares, and the whole text through the flavour detection; each must accept or throw
// fusedep::Error.
#include "fuzz/fuzz_support.h"
#include "print/mix_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes = fusedep::fuzz::Bytes(data, size);
  (void)fusedep::DetectMixFlavor(bytes);
  for (const fusedep::GcodeFlavor flavor :
       {fusedep::GcodeFlavor::kMarlin, fusedep::GcodeFlavor::kRrf})
    fusedep::fuzz::OnlyErrors([&] {
      fusedep::MixInterpreter in({5, flavor, 0});
      std::size_t start = 0;
      std::int64_t line = 0;
      while (start <= bytes.size()) {
        std::size_t nl = bytes.find('\n', start);
        if (nl == std::string_view::npos) nl = bytes.size();
        in.Feed(bytes.substr(start, nl - start), ++line);
        if (in.HasMix()) in.CheckExtrusion(line);
        start = nl + 1;
      }
    });
  return 0;
}
