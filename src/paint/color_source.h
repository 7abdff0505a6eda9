// Where a painted object's colour comes from: a colour per point of the object (mm, machine
// coordinates), as linear-sRGB reflectance in [0, 1]^3.
//
// Sources, by their command-line spec (`fusedep paint --color SPEC`):
//   gradient:z:C1,C2[,...]           colours evenly spaced from the object's lowest to highest Z
//                                    (linear interpolation in linear light between neighbours)
//   gradient:DX,DY,DZ:C1,C2[,...]    the same along a direction (its extent over the object)
//   image:FILE[:VIEW]                an image projected onto the object; VIEW is where it is
//                                    projected from: -y (the front, default), +y, -x, +x, +z
//                                    (the top), -z, or cylinder
//   mesh:FILE.obj[:DX,DY,DZ]         a textured mesh (OBJ + MTL + image): the colour of the
//                                    nearest surface point (mesh_source.h); DX,DY,DZ (mm) places
//                                    it, else it is centred on the object and put on its floor
//   tool[:C0,C1,...]                 colour by tool: every move takes the colour of the tool
//                                    (T<n>) that prints it, C<n> for tool n, or without colours
//                                    the slicer's (ToolColorsOf); a tool the object uses without
//                                    a colour is an error
// Colours are hex sRGB, "#rrggbb" or "rrggbb". Planar projections stretch the image over the
// object's bounding box as seen from VIEW (image right and down are, from -y: +x and -z; +y: -x,
// -z; -x: -y, -z; +x: +y, -z; +z: +x, -y; -z: -x, -y) and colour every point by the image pixel
// it projects onto (bilinear in linear light). "cylinder" wraps the image once around the
// vertical axis through the box's centre: the image's middle column faces -y, columns grow
// counter-clockwise seen from above, row 0 at the top of the box.
#pragma once
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace fusedep {

struct Box {
  std::array<double, 3> lo{}, hi{};  // mm
  double floor = 0;  // z of the underside of the object's first layer (on the bed, or a raft)
};

class ColorSource {
 public:
  virtual ~ColorSource() = default;
  // Linear-sRGB colour at point p (mm).
  virtual std::array<double, 3> At(const std::array<double, 3>& p) const = 0;
  // The colour of tool `tool`'s extrusion at p: At(p) for every source but colour by tool.
  virtual std::array<double, 3> AtTool(const std::array<double, 3>& p, int tool) const {
    (void)tool;
    return At(p);
  }
  // The colour of extrusion that is not seen (visibility weight 0: infill, inner walls, supports),
  // which scores nothing and which the planners replace by the next seen colour: a source may
  // answer it approximately when the exact answer is costly (a mesh: the triangle of the nearest
  // sample instead of the nearest triangle). Default: AtTool.
  virtual std::array<double, 3> AtHidden(const std::array<double, 3>& p, int tool) const {
    return AtTool(p, tool);
  }
  // What the source noticed while loading (one line each: a texture found by its file name).
  virtual std::vector<std::string> Warnings() const { return {}; }
  // The direction the source is best seen from (unit vector towards the viewer): the preview's
  // first view.
  virtual std::array<double, 3> View() const = 0;
};

// What colour by tool needs of the G-code: the slicer's colour per tool ("#rrggbb", "" where it
// names none; ToolColorsOf) and the tools the object's moves use (bit n: tool n).
struct ToolContext {
  std::vector<std::string> slicer_colors;
  std::uint32_t tools_used = 1;
};

// Parses a spec (above) for an object with bounding box `box`. Throws Error naming the problem
// (unknown kind or view, bad colour, an unreadable image or mesh, a mesh that does not fit, a tool
// without a colour).
std::unique_ptr<ColorSource> MakeColorSource(const std::string& spec, const Box& box,
                                             const ToolContext& tools = {});

// Whether `spec` is a colour source spec (starts with a kind: "gradient:", "image:", "mesh:",
// "tool"), as opposed to NAME=SOURCE.
bool IsColorSourceSpec(const std::string& spec);

}  // namespace fusedep
