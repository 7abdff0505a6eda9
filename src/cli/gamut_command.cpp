// `fusedep gamut IMAGE -o OUT.png`: the image as close as the materials can make it.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <chrono>
#include <cmath>

#include "cli/common.h"
#include "color/delta_e.h"
#include "print/simulate.h"
#include "util/error.h"
#include "util/files.h"

namespace fusedep::cli {

namespace {

struct GamutArgs {
  std::string image, output;
  int width = 0;
  CommonOptions common;
};

void RunGamut(const GamutArgs& a) {
  const auto start = std::chrono::steady_clock::now();
  ApplyThreads(a.common.threads);
  const Image img = LoadTargetImage(a.image, a.width);
  const Materials materials = LoadMaterialsOption(a.common);
  const GamutMap gamut = LoadGamut(materials, a.common);
  const GamutMapped mapped = gamut.Map(img);
  Image out;
  out.width = img.width;
  out.height = img.height;
  out.rgb.resize(mapped.srgb.size());
  double de_sum = 0, de_max = 0;
  std::size_t outside = 0;
  for (std::size_t p = 0; p < img.Pixels(); ++p) {
    color::Vec3<double> src{}, dst{};
    for (int c = 0; c < 3; ++c) {
      const float v = mapped.srgb[3 * p + c];
      if (!std::isfinite(v)) throw Error("gamut mapping produced a non-finite colour");
      out.rgb[3 * p + c] = static_cast<std::uint8_t>(std::lround(std::clamp(v, 0.0f, 1.0f) * 255));
      src[c] = img.rgb[3 * p + c] / 255.0;
      dst[c] = mapped.lab[3 * p + c];
    }
    const double de = color::DeltaE76(color::SrgbToLab(src), dst);
    de_sum += de;
    de_max = std::max(de_max, de);
    if (de > 1.0) ++outside;
  }
  SavePng(a.output, out);
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  fmt::print("{}: {}x{} px gamut-mapped to {} ({})\n", a.output, img.width, img.height,
             materials.name, fmt::join(materials.Names(), ", "));
  fmt::print(
      "  DeltaE76 from the original: mean {:.2f}, max {:.2f}; {:.1f}% of pixels outside the "
      "gamut (DeltaE76 > 1); {:.2f} s\n",
      de_sum / img.Pixels(), de_max, 100.0 * outside / img.Pixels(), secs);
}

}  // namespace

void RegisterGamutCommand(CLI::App& app) {
  auto args = std::make_shared<GamutArgs>();
  CLI::App* cmd = app.add_subcommand(
      "gamut", "Map an image into the colours the materials can make (minimum DeltaE in CIELAB)");
  cmd->add_option("IMAGE", args->image, "Input image (PNG or JPEG)")->required();
  cmd->add_option("-o,--output", args->output, "Output PNG")->required()->check(NonEmptyPath());
  cmd->add_option("--width", args->width, "Resize to this width first (pixels)")
      ->check(PixelSize());
  AddCommonOptions(cmd, args->common);
  cmd->callback([args] {
    OutputTransaction outputs;
    RunGamut(*args);
    outputs.Commit();
  });
}

}  // namespace fusedep::cli
