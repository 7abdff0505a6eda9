// Writes procedural images (learn/data.h, the generator of the training and validation data)
// as PNGs, for evaluating planners on images of the kind the policy is trained on:
//   bench_learn_procedural [OUT_DIR] [--count N] [--size PX] [--seed S]   (default out/procedural)
// Image k is ProceduralImage(S + k, PX, PX), named procedural-<S + k>.png. The default seed,
// 7000001, is neither the training data's (data_seed 1) nor the validation crops'
// (validation_seed 1000003, configs/default.json), so these images are held out from training.
#include <fmt/format.h>

#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>

#include "image/image.h"
#include "learn/data.h"

int main(int argc, char** argv) {
  const std::filesystem::path out = argc > 1 ? argv[1] : "out/procedural";
  int count = 20, size = 512;
  std::uint64_t seed = 7000001;
  try {
    for (int i = 2; i + 1 < argc; i += 2) {
      const std::string a = argv[i];
      if (a == "--count")
        count = std::stoi(argv[i + 1]);
      else if (a == "--size")
        size = std::stoi(argv[i + 1]);
      else if (a == "--seed")
        seed = std::stoull(argv[i + 1]);
      else
        throw std::runtime_error("unknown option " + a);
    }
    std::filesystem::create_directories(out);
    for (int k = 0; k < count; ++k) {
      const std::uint64_t s = seed + static_cast<std::uint64_t>(k);
      fusedep::SavePng(out / fmt::format("procedural-{}.png", s),
                       fusedep::learn::ProceduralImage(s, size, size));
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_learn_procedural: %s\n", e.what());
    return 1;
  }
  return 0;
}
