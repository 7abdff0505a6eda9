// Fuzzes the textured-mesh reader (paint's `--color mesh:`): the input is an OBJ and an MTL
// separated by a line "#--mtl--" (the OBJ names its library; the MTL may name tex.png, a 4 x 2
// texture written beside them). An accepted mesh is indexed and queried for its nearest surface
// point and colour, which must be finite. Each step must accept or throw fusedep::Error with a
// one-line message.
#include <cmath>

#include "fuzz/fuzz_support.h"
#include "image/image.h"
#include "paint/mesh_source.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const bool texture = [] {
    fusedep::Image img;
    img.width = 4;
    img.height = 2;
    img.rgb = {230, 30, 30, 30,  170, 70,  30, 30, 230, 240, 240, 240,
               0,   0,  0,  255, 255, 255, 90, 90, 90,  10,  200, 10};
    fusedep::SavePng(fusedep::fuzz::InputFile("", "tex.png"), img);
    return true;
  }();
  (void)texture;
  const std::string_view bytes = fusedep::fuzz::Bytes(data, size);
  constexpr std::string_view kSeparator = "\n#--mtl--\n";
  const auto cut = bytes.find(kSeparator);
  const std::string_view obj = bytes.substr(0, cut);
  const std::string_view mtl =
      cut == std::string_view::npos ? std::string_view{} : bytes.substr(cut + kSeparator.size());
  fusedep::fuzz::InputFile(mtl, "lib.mtl");
  const auto file = fusedep::fuzz::InputFile(obj, "mesh.obj");
  fusedep::fuzz::OnlyOneLineErrors([&] {
    const fusedep::TexturedMesh mesh = fusedep::LoadTexturedMesh(file.string());
    const fusedep::MeshNearest nearest(mesh);
    for (const std::array<double, 3>& p :
         {std::array<double, 3>{0, 0, 0}, {1, 2, 3}, {-50, 20, 7.5}}) {
      const auto hit = nearest.Nearest(p);
      const auto c = fusedep::MeshColor(mesh, hit.face, hit.at.bary);
      for (double v : c)
        if (!std::isfinite(v)) __builtin_trap();
      if (!std::isfinite(hit.at.distance2)) __builtin_trap();
    }
  });
  return 0;
}
