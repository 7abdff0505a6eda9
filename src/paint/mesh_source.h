// A textured mesh as a colour source: every point takes the colour of the nearest point of the
// mesh's surface (`fusedep paint --color mesh:MODEL.obj[:DX,DY,DZ]`, docs/paint.md).
//
// Loading (tinyobjloader): an OBJ with its MTL library (`mtllib`, found beside the OBJ), faces
// triangulated. Units are mm. A face's colour is its material's diffuse texture `map_Kd` (PNG or
// JPEG, path relative to the OBJ's folder) when it has one, else the OBJ's per-vertex colours
// (`v x y z r g b`, sRGB in [0, 1], as MeshLab and photogrammetry tools write them; interpolated
// in linear light) when every vertex has one, else its material's `Kd` (read as linear RGB). Kd
// is not multiplied into a texture. Every face needs a material (`usemtl`) unless the OBJ has
// vertex colours. A texture path written on another machine (Windows' ".\NAME.jpg" or
// "C:\...\NAME.jpg", an absolute path) is looked up by its file name in the OBJ's folder, with a
// warning. `map_Kd` options: -o u v (offset) and -s u v (scale) map a UV to u s_u + o_u,
// v s_v + o_v; -clamp on clamps instead of wrapping; the others are read and ignored.
//
// Files and bounds. fusedep reads the OBJ, each MTL and each texture itself (util/files.h's
// ReadFile: regular files only, so a FIFO or device is refused, never read, each within its size
// limit), and hands tinyobjloader only text. A file named inside another (mtllib in the OBJ,
// map_Kd in an MTL) must lie in the naming file's folder (ResolveNamedFile: relative, no '..',
// no link leading out). Every number of a v, vt or vn line must be finite and within
// kMaxMeshCoordinate (tinyobjloader reads "nan" as 0 and 1e999 as infinity, which passed the fit
// check). A texture file used by several materials is loaded once, and a mesh's textures hold at
// most kMaxTexturePixels together, kept as 8-bit sRGB (3 bytes a pixel) and turned into linear
// light when sampled.
//
// Texture lookup: the surface point's UV is the barycentric interpolation of its triangle's
// corner UVs; u runs right and v up (OBJ's convention: v = 0 is the image's bottom row). UVs
// outside [0, 1] wrap (repeat), as renderers tile them; samples are bilinear in linear light
// between pixel centres, wrapping across the image's edges too.
//
// Nearest surface point (nanoflann): a k-d tree over sample points of the triangles (each
// triangle cut into k x k similar pieces so that no piece's centroid is farther than r from any
// point of its piece); the triangle of the nearest sample gives an exact distance d, and every
// triangle that could be nearer has a sample within d + r, so the exact point-triangle distance
// over those candidates is the exact nearest point.
//
// Placement: the mesh is moved into machine coordinates by an offset (mesh + offset = machine).
// Without one given, the mesh's bounding box is centred on the G-code object's in x and y and its
// bottom put on the object's floor (Box::floor: the bed, z = 0, or the top of a raft), as a
// slicer places an object. Either way the sizes must match
// (kMeshFitTolerance): x and y sizes (the G-code's extrusion centre lines lie about half a line
// width inside the surface), and the mesh's top against the G-code's top layer.
#pragma once
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "paint/color_source.h"

namespace fusedep {

// A size may differ by the larger of 1 mm and 2 % of the size.
inline constexpr double kMeshFitAbsolute = 1.0;   // mm
inline constexpr double kMeshFitRelative = 0.02;  // of the larger size
// The most triangles and index samples a mesh may have.
inline constexpr std::int64_t kMaxMeshTriangles = 20'000'000;
inline constexpr std::uint64_t kMaxMeshFileBytes = 256ull << 20;  // an OBJ
inline constexpr std::uint64_t kMaxMtlFileBytes = 4ull << 20;     // an MTL
inline constexpr double kMaxMeshCoordinate = 1.0e7;               // mm (print/printer.h's bound)
inline constexpr std::int64_t kMaxTexturePixels = std::int64_t{64} << 20;  // all textures

struct MeshMaterial {
  std::string name;
  std::array<double, 3> kd{1, 1, 1};  // linear RGB
  int texture = -1;                   // index into TexturedMesh::textures, -1: Kd only
  std::array<double, 2> uv_scale{1, 1}, uv_offset{0, 0};  // map_Kd -s and -o
  bool clamp = false;                                     // map_Kd -clamp on
};

struct MeshTexture {
  int width = 0, height = 0;
  std::vector<std::uint8_t> srgb;  // width x height x 3, 8-bit sRGB, row 0 at the top
};

struct TexturedMesh {
  std::vector<std::array<double, 3>> vertices;     // mm
  std::vector<std::array<std::int32_t, 3>> faces;  // vertex indices
  std::vector<std::array<double, 6>> face_uv;      // u0 v0 u1 v1 u2 v2 (unused without texture)
  std::vector<std::int32_t> face_material;         // index into materials, -1: none
  std::vector<MeshMaterial> materials;
  std::vector<MeshTexture> textures;
  std::vector<std::array<double, 3>> vertex_colors;  // linear RGB per vertex, or empty
  std::vector<std::string> warnings;                 // one line each
};

// Reads an OBJ, its MTL and textures. Throws Error (one line, naming the file) for a missing or
// unreadable OBJ, MTL or texture, a file named outside the naming file's folder, a number that is
// not finite or out of range, textures over kMaxTexturePixels, a face without a material, a
// textured face without UVs, or no faces.
TexturedMesh LoadTexturedMesh(const std::string& obj_path);

// Exact closest point of triangle (a, b, c) to p, with its barycentric coordinates (of a, b, c).
struct TrianglePoint {
  std::array<double, 3> point{};
  std::array<double, 3> bary{};
  double distance2 = 0;
};
TrianglePoint ClosestPointOnTriangle(const std::array<double, 3>& p, const std::array<double, 3>& a,
                                     const std::array<double, 3>& b,
                                     const std::array<double, 3>& c);

// The nearest surface point of a mesh to query points.
class MeshNearest {
 public:
  explicit MeshNearest(const TexturedMesh& mesh);  // the mesh must outlive it
  ~MeshNearest();
  struct Hit {
    std::int32_t face = -1;
    TrianglePoint at;
  };
  Hit Nearest(const std::array<double, 3>& p) const;
  // The triangle of the sample nearest to p and the point of it nearest to p: the nearest
  // triangle's when p is within the samples' reach of the surface, a near one otherwise (one
  // k-d tree query, for points whose colour is not seen).
  Hit NearSample(const std::array<double, 3>& p) const;

 private:
  struct Index;
  std::unique_ptr<Index> index_;
};

// The colour of a mesh at a surface point: its material's texture at the interpolated UV, or Kd.
std::array<double, 3> MeshColor(const TexturedMesh& mesh, std::int32_t face,
                                const std::array<double, 3>& bary);
// Bilinear texture sample at (u, v), wrapping (u right, v up), or clamped to [0, 1].
std::array<double, 3> SampleTexture(const MeshTexture& t, double u, double v, bool clamp = false);

// The offset that places the mesh on the G-code object's box (see above), `offset` when given.
// Throws Error when the sizes do not match, naming both.
std::array<double, 3> FitMesh(const TexturedMesh& mesh, const Box& object,
                              const std::optional<std::array<double, 3>>& offset,
                              const std::string& name);

// The colour source of spec "mesh:FILE[:DX,DY,DZ]" (the part after "mesh:").
std::unique_ptr<ColorSource> MakeMeshSource(const std::string& spec_rest, const Box& object,
                                            const std::string& spec);

}  // namespace fusedep
