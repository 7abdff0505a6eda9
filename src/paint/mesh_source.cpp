// A textured mesh as a colour source: loading, nearest surface point, texture lookup, placement
// (mesh_source.h).
#include "paint/mesh_source.h"

#include <fmt/format.h>
#include <tiny_obj_loader.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <map>
#include <nanoflann.hpp>
#include <sstream>

#include "color/color_space.h"
#include "image/image.h"
#include "util/error.h"
#include "util/files.h"
#include "util/text.h"

namespace fusedep {

namespace {

namespace fs = std::filesystem;
using Vec = std::array<double, 3>;

Vec Sub(const Vec& a, const Vec& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
double Dot(const Vec& a, const Vec& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec Along(const Vec& a, const Vec& ab, const Vec& ac, double s, double t) {
  return {a[0] + s * ab[0] + t * ac[0], a[1] + s * ab[1] + t * ac[1], a[2] + s * ab[2] + t * ac[2]};
}

// The first line of a loader's message, without the trailing break.
std::string FirstLine(const std::string& s) {
  const auto p = s.find('\n');
  return s.substr(0, p);
}

// Reads the MTL libraries an OBJ names, each through ReadFile and only from the OBJ's folder,
// and remembers which file each material came from (its textures are relative to that file).
class CheckedMaterialReader : public tinyobj::MaterialReader {
 public:
  explicit CheckedMaterialReader(fs::path obj) : obj_(std::move(obj)) {}
  bool operator()(const std::string& name, std::vector<tinyobj::material_t>* materials,
                  std::map<std::string, int>* map, std::string* warn, std::string* err) override {
    const fs::path file = ResolveNamedFile(obj_, name, "mtllib");
    std::string text;
    try {
      text = ReadFile(file, kMaxMtlFileBytes);
    } catch (const Error& e) {
      throw Error(
          fmt::format("{}: its MTL library is missing or unreadable: {}", obj_.string(), e.what()));
    }
    std::istringstream in(text);
    tinyobj::LoadMtl(map, materials, &in, warn, err);
    source_.resize(materials->size(), file);
    return true;
  }
  // The MTL file material `i` was read from.
  const fs::path& Source(std::size_t i) const { return source_.at(i); }

 private:
  fs::path obj_;
  std::vector<fs::path> source_;
};

// Every number of the OBJ's v, vt and vn lines: finite, within kMaxMeshCoordinate.
void CheckObjNumbers(std::string_view text, const std::string& name) {
  std::size_t line = 0;
  for (std::size_t start = 0; start < text.size();) {
    std::size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view l = text.substr(start, end - start);
    start = end + 1;
    ++line;
    while (!l.empty() && (l.front() == ' ' || l.front() == '\t')) l.remove_prefix(1);
    const bool vertex =
        l.size() > 1 && l[0] == 'v' &&
        (l[1] == ' ' || l[1] == '\t' ||
         ((l[1] == 't' || l[1] == 'n') && l.size() > 2 && (l[2] == ' ' || l[2] == '\t')));
    if (!vertex) continue;
    l.remove_prefix(l.find_first_of(" \t"));
    while (!l.empty()) {
      const std::size_t a = l.find_first_not_of(" \t\r");
      if (a == std::string_view::npos) break;
      const std::size_t b = std::min(l.find_first_of(" \t\r", a), l.size());
      const std::string_view word = l.substr(a, b - a);
      l.remove_prefix(b);
      if (word.front() == '#') break;  // a comment ends the line
      double v = 0;
      const char* first = word.data() + (word.front() == '+' ? 1 : 0);
      const auto [ptr, ec] = std::from_chars(first, word.data() + word.size(), v);
      if (ec != std::errc() || ptr != word.data() + word.size() || !std::isfinite(v) ||
          std::abs(v) > kMaxMeshCoordinate)
        throw Error(fmt::format("{}: line {}: '{}' is not a finite number within +-{:g}", name,
                                line, Printable(word), kMaxMeshCoordinate));
    }
  }
}

// A texture path written on another machine: backslashes (Windows' ".\\NAME.jpg"), a drive letter
// or an absolute path.
bool ForeignPath(const std::string& p) {
  return p.find('\\') != std::string::npos || fs::path(p).is_absolute() ||
         (p.size() > 1 && p[1] == ':');
}

// 8-bit sRGB to linear light, the values SampleTexture interpolates.
const std::array<float, 256>& LinearOfByte() {
  static const std::array<float, 256> table = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) t[i] = static_cast<float>(color::SrgbToLinear(i / 255.0));
    return t;
  }();
  return table;
}

// The texture file a material of MTL file `mtl` names (ResolveNamedFile: inside its folder). A
// path written on another machine is looked for by its file name in that folder (with a warning);
// when that is not there either, the path is refused as ResolveNamedFile refuses it.
fs::path TextureFile(const fs::path& mtl, const std::string& texname, const std::string& material,
                     const std::string& name, std::vector<std::string>& warnings) {
  if (ForeignPath(texname)) {
    const std::string leaf = texname.substr(texname.find_last_of("/\\") + 1);
    std::error_code ec;
    if (!leaf.empty() && leaf != texname && fs::is_regular_file(mtl.parent_path() / leaf, ec)) {
      warnings.push_back(fmt::format(
          "{}: texture '{}' of material '{}' read as '{}' in the folder of {}", name,
          Printable(texname), Printable(material), Printable(leaf), mtl.filename().string()));
      return ResolveNamedFile(mtl, leaf, "map_Kd");
    }
  }
  return ResolveNamedFile(mtl, texname, "map_Kd");
}

void ReadMaterials(const std::vector<tinyobj::material_t>& materials,
                   const CheckedMaterialReader& files, const std::string& name,
                   TexturedMesh& mesh) {
  std::map<fs::path, int> loaded;  // texture file -> index: a shared texture is read once
  std::int64_t pixels = 0;
  for (std::size_t k = 0; k < materials.size(); ++k) {
    const tinyobj::material_t& m = materials[k];
    MeshMaterial mm;
    mm.name = m.name;
    for (int i = 0; i < 3; ++i) mm.kd[i] = std::clamp(double(m.diffuse[i]), 0.0, 1.0);
    if (!m.diffuse_texname.empty()) {
      const fs::path file =
          TextureFile(files.Source(k), m.diffuse_texname, m.name, name, mesh.warnings);
      std::error_code ec;
      const fs::path key = fs::weakly_canonical(file, ec);
      if (const auto it = loaded.find(key); it != loaded.end()) {
        mm.texture = it->second;
      } else {
        if (!fs::exists(file))
          throw Error(fmt::format("{}: texture '{}' of material '{}' not found ({})", name,
                                  Printable(m.diffuse_texname), Printable(m.name), file.string()));
        Image img = LoadImage(file);  // its error names the file
        pixels += img.Pixels();
        if (pixels > kMaxTexturePixels)
          throw Error(fmt::format("{}: its textures hold more than {} Mpx together ({} is {} x {})",
                                  name, kMaxTexturePixels >> 20, file.string(), img.width,
                                  img.height));
        mm.texture = static_cast<int>(mesh.textures.size());
        mesh.textures.push_back({img.width, img.height, std::move(img.rgb)});
        loaded.emplace(key, mm.texture);
      }
      const tinyobj::texture_option_t& o = m.diffuse_texopt;
      mm.uv_scale = {o.scale[0], o.scale[1]};
      mm.uv_offset = {o.origin_offset[0], o.origin_offset[1]};
      mm.clamp = o.clamp;
    }
    mesh.materials.push_back(std::move(mm));
  }
}

void ReadFaces(const tinyobj::attrib_t& attrib, const std::vector<tinyobj::shape_t>& shapes,
               const std::string& name, TexturedMesh& mesh) {
  for (std::size_t v = 0; v + 2 < attrib.vertices.size(); v += 3)
    mesh.vertices.push_back({attrib.vertices[v], attrib.vertices[v + 1], attrib.vertices[v + 2]});
  if (attrib.colors.size() == attrib.vertices.size())  // every vertex has a colour (sRGB)
    for (std::size_t v = 0; v + 2 < attrib.colors.size(); v += 3)
      mesh.vertex_colors.push_back(
          {color::SrgbToLinear(std::clamp(double(attrib.colors[v]), 0.0, 1.0)),
           color::SrgbToLinear(std::clamp(double(attrib.colors[v + 1]), 0.0, 1.0)),
           color::SrgbToLinear(std::clamp(double(attrib.colors[v + 2]), 0.0, 1.0))});
  for (const tinyobj::shape_t& shape : shapes) {
    const auto& idx = shape.mesh.indices;
    for (std::size_t f = 0; f < shape.mesh.num_face_vertices.size(); ++f) {
      if (shape.mesh.num_face_vertices[f] != 3) continue;  // lines and points: no surface
      int material = shape.mesh.material_ids[f];
      if (material < 0 || material >= static_cast<int>(mesh.materials.size())) {
        if (mesh.vertex_colors.empty())
          throw Error(fmt::format("{}: face {} of '{}' has no material (usemtl)", name,
                                  mesh.faces.size() + 1, shape.name));
        material = -1;  // coloured by its vertices
      }
      const bool textured =
          material >= 0 && mesh.materials[static_cast<std::size_t>(material)].texture >= 0;
      std::array<std::int32_t, 3> face{};
      std::array<double, 6> uv{};
      for (int k = 0; k < 3; ++k) {
        const tinyobj::index_t& i = idx[f * 3 + static_cast<std::size_t>(k)];
        face[k] = i.vertex_index;
        if (i.vertex_index < 0 || static_cast<std::size_t>(i.vertex_index) >= mesh.vertices.size())
          throw Error(fmt::format("{}: face {} names a vertex that is not there", name,
                                  mesh.faces.size() + 1));
        if (textured) {
          if (i.texcoord_index < 0 ||
              2 * static_cast<std::size_t>(i.texcoord_index) + 1 >= attrib.texcoords.size())
            throw Error(fmt::format(
                "{}: face {} uses the texture of material '{}' but has no UVs (vt)", name,
                mesh.faces.size() + 1, mesh.materials[static_cast<std::size_t>(material)].name));
          uv[2 * k] = attrib.texcoords[2 * static_cast<std::size_t>(i.texcoord_index)];
          uv[2 * k + 1] = attrib.texcoords[2 * static_cast<std::size_t>(i.texcoord_index) + 1];
        }
      }
      mesh.faces.push_back(face);
      mesh.face_uv.push_back(uv);
      mesh.face_material.push_back(material);
      if (static_cast<std::int64_t>(mesh.faces.size()) > kMaxMeshTriangles)
        throw Error(fmt::format("{}: more than {} triangles", name, kMaxMeshTriangles));
    }
  }
  if (mesh.faces.empty()) throw Error(fmt::format("{}: the mesh has no faces", name));
}

// The longest edge of face f.
double LongestEdge(const TexturedMesh& mesh, std::size_t f) {
  const auto& t = mesh.faces[f];
  double l = 0;
  for (int k = 0; k < 3; ++k) {
    const Vec d = Sub(mesh.vertices[static_cast<std::size_t>(t[k])],
                      mesh.vertices[static_cast<std::size_t>(t[(k + 1) % 3])]);
    l = std::max(l, std::sqrt(Dot(d, d)));
  }
  return l;
}

class MeshSource : public ColorSource {
 public:
  MeshSource(TexturedMesh mesh, const Vec& offset)
      : mesh_(std::move(mesh)), nearest_(mesh_), offset_(offset) {}
  Vec At(const Vec& p) const override {
    const MeshNearest::Hit hit = nearest_.Nearest(Sub(p, offset_));
    return MeshColor(mesh_, hit.face, hit.at.bary);
  }
  Vec AtHidden(const Vec& p, int) const override {
    const MeshNearest::Hit hit = nearest_.NearSample(Sub(p, offset_));
    return MeshColor(mesh_, hit.face, hit.at.bary);
  }
  Vec View() const override { return {0, -1, 0}; }
  std::vector<std::string> Warnings() const override { return mesh_.warnings; }

 private:
  TexturedMesh mesh_;
  MeshNearest nearest_;
  Vec offset_;
};

// "DX,DY,DZ" as three finite numbers; nothing when it is not.
std::optional<Vec> ParseOffset(const std::string& s) {
  Vec o{};
  std::size_t start = 0;
  for (int i = 0; i < 3; ++i) {
    const auto comma = s.find(',', start);
    if ((i < 2) == (comma == std::string::npos)) return std::nullopt;
    const std::string part = s.substr(start, comma - start);
    try {
      std::size_t used = 0;
      o[i] = std::stod(part, &used);
      if (used != part.size() || !std::isfinite(o[i])) return std::nullopt;
    } catch (const std::exception&) {
      return std::nullopt;
    }
    start = comma + 1;
  }
  return o;
}

}  // namespace

namespace {

TexturedMesh ReadTexturedMesh(const std::string& obj_path) {
  std::error_code ec;
  if (!fs::exists(obj_path, ec)) throw Error(fmt::format("{}: no such mesh file", obj_path));
  const std::string text = ReadFile(obj_path, kMaxMeshFileBytes);
  CheckObjNumbers(text, obj_path);
  CheckedMaterialReader files{fs::path(obj_path)};
  tinyobj::attrib_t attrib;
  std::vector<tinyobj::shape_t> shapes;
  std::vector<tinyobj::material_t> materials;
  std::string warn, err;
  std::istringstream in(text);
  if (!tinyobj::LoadObj(&attrib, &shapes, &materials, &warn, &err, &in, &files, true, false))
    throw Error(fmt::format("{}: cannot read the OBJ: {}", obj_path, Printable(FirstLine(err))));
  if (const auto p = warn.find("not found in .mtl"); p != std::string::npos)
    throw Error(fmt::format("{}: {}", obj_path,
                            Printable(FirstLine(warn.substr(warn.rfind('\n', p) + 1)), 200)));
  if (materials.empty() && attrib.colors.size() != attrib.vertices.size())
    throw Error(fmt::format(
        "{}: no materials (the OBJ names no MTL library, mtllib) and no vertex colours", obj_path));
  TexturedMesh mesh;
  ReadMaterials(materials, files, obj_path, mesh);
  ReadFaces(attrib, shapes, obj_path, mesh);
  return mesh;
}

}  // namespace

TexturedMesh LoadTexturedMesh(const std::string& obj_path) {
  try {
    return ReadTexturedMesh(obj_path);
  } catch (const Error& e) {  // names and paths from the files: one printable line
    throw Error(Printable(e.what(), kMessageBytes));
  }
}

TrianglePoint ClosestPointOnTriangle(const Vec& p, const Vec& a, const Vec& b, const Vec& c) {
  // The Voronoi regions of the triangle's vertices, edges and face, in that order.
  const Vec ab = Sub(b, a), ac = Sub(c, a), ap = Sub(p, a);
  TrianglePoint r;
  auto done = [&](double u, double v, double w) {
    r.bary = {u, v, w};
    r.point = Along(a, ab, ac, v, w);
    const Vec d = Sub(p, r.point);
    r.distance2 = Dot(d, d);
    return r;
  };
  const double d1 = Dot(ab, ap), d2 = Dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return done(1, 0, 0);
  const Vec bp = Sub(p, b);
  const double d3 = Dot(ab, bp), d4 = Dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return done(0, 1, 0);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0 && d1 - d3 > 0) {
    const double v = d1 / (d1 - d3);
    return done(1 - v, v, 0);
  }
  const Vec cp = Sub(p, c);
  const double d5 = Dot(ab, cp), d6 = Dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return done(0, 0, 1);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0 && d2 - d6 > 0) {
    const double w = d2 / (d2 - d6);
    return done(1 - w, 0, w);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0 && (d4 - d3) + (d5 - d6) > 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return done(0, 1 - w, w);
  }
  const double sum = va + vb + vc;
  if (!(sum > 0)) return done(1, 0, 0);  // degenerate: a vertex is as good as any point
  const double v = vb / sum, w = vc / sum;
  return done(1 - v - w, v, w);
}

// Sample points of the triangles in a k-d tree, each tagged with its face.
struct MeshNearest::Index {
  std::vector<Vec> points;
  std::vector<std::int32_t> face;
  double reach = 0;  // no point of a piece is farther than this from the piece's sample
  std::size_t kdtree_get_point_count() const { return points.size(); }
  double kdtree_get_pt(std::size_t i, std::size_t dim) const { return points[i][dim]; }
  template <class B>
  bool kdtree_get_bbox(B&) const {
    return false;
  }
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Index>,
                                                   Index, 3, std::uint32_t>;
  std::unique_ptr<Tree> tree;
  const TexturedMesh* mesh = nullptr;
};

MeshNearest::MeshNearest(const TexturedMesh& mesh) : index_(std::make_unique<Index>()) {
  Index& ix = *index_;
  ix.mesh = &mesh;
  std::vector<double> edges(mesh.faces.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) edges[f] = LongestEdge(mesh, f);
  std::vector<double> sorted = edges;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  double spacing = std::max(sorted[sorted.size() / 2], 1e-6);
  // Pieces of at most `spacing` a side, the spacing doubled until the samples are few enough.
  auto count = [&](double s) {
    double n = 0;
    for (double l : edges) n += std::pow(std::max(1.0, std::ceil(l / s)), 2);
    return n;
  };
  while (count(spacing) > 4.0 * double(mesh.faces.size()) + 1e6) spacing *= 2;
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& t = mesh.faces[f];
    const Vec& a = mesh.vertices[static_cast<std::size_t>(t[0])];
    const Vec ab = Sub(mesh.vertices[static_cast<std::size_t>(t[1])], a);
    const Vec ac = Sub(mesh.vertices[static_cast<std::size_t>(t[2])], a);
    const int k = static_cast<int>(std::max(1.0, std::ceil(edges[f] / spacing)));
    // A piece's centroid is within 2/3 of its longest edge (edges[f] / k) of any of its points.
    ix.reach = std::max(ix.reach, 2.0 / 3.0 * edges[f] / k);
    for (int i = 0; i < k; ++i)
      for (int j = 0; i + j < k; ++j) {
        ix.points.push_back(Along(a, ab, ac, (i + 1.0 / 3) / k, (j + 1.0 / 3) / k));
        ix.face.push_back(static_cast<std::int32_t>(f));
        if (i + j + 1 < k) {
          ix.points.push_back(Along(a, ab, ac, (i + 2.0 / 3) / k, (j + 2.0 / 3) / k));
          ix.face.push_back(static_cast<std::int32_t>(f));
        }
      }
  }
  ix.tree = std::make_unique<Index::Tree>(3, ix, nanoflann::KDTreeSingleIndexAdaptorParams(16));
}

MeshNearest::~MeshNearest() = default;

MeshNearest::Hit MeshNearest::NearSample(const Vec& p) const {
  const Index& ix = *index_;
  std::uint32_t first = 0;
  double first_d2 = 0;
  ix.tree->knnSearch(p.data(), 1, &first, &first_d2);
  const auto& t = ix.mesh->faces[static_cast<std::size_t>(ix.face[first])];
  return {ix.face[first],
          ClosestPointOnTriangle(p, ix.mesh->vertices[static_cast<std::size_t>(t[0])],
                                 ix.mesh->vertices[static_cast<std::size_t>(t[1])],
                                 ix.mesh->vertices[static_cast<std::size_t>(t[2])])};
}

MeshNearest::Hit MeshNearest::Nearest(const Vec& p) const {
  const Index& ix = *index_;
  const TexturedMesh& mesh = *ix.mesh;
  auto exact = [&](std::int32_t f) {
    const auto& t = mesh.faces[static_cast<std::size_t>(f)];
    return ClosestPointOnTriangle(p, mesh.vertices[static_cast<std::size_t>(t[0])],
                                  mesh.vertices[static_cast<std::size_t>(t[1])],
                                  mesh.vertices[static_cast<std::size_t>(t[2])]);
  };
  Hit best = NearSample(p);
  const double radius = std::sqrt(best.at.distance2) + ix.reach;
  thread_local std::vector<std::pair<std::uint32_t, double>> found;  // kept: no allocation
  found.clear();
  ix.tree->radiusSearch(p.data(), radius * radius * (1 + 1e-12), found,
                        nanoflann::SearchParams(32, 0, false));
  for (const auto& [i, d2] : found) {
    const std::int32_t f = ix.face[i];
    if (f == best.face) continue;
    const TrianglePoint at = exact(f);
    if (at.distance2 < best.at.distance2 || (at.distance2 == best.at.distance2 && f < best.face))
      best = {f, at};
  }
  return best;
}

std::array<double, 3> SampleTexture(const MeshTexture& t, double u, double v, bool clamp) {
  // Pixel centres at (x + 0.5) / w; v up, so row 0 (the top) is v near 1.
  if (clamp) {
    u = std::clamp(u, 0.0, 1.0);
    v = std::clamp(v, 0.0, 1.0);
  }
  const double x = clamp ? std::clamp(u * t.width - 0.5, 0.0, t.width - 1.0)
                         : (u - std::floor(u)) * t.width - 0.5;
  const double y = clamp ? std::clamp((1 - v) * t.height - 0.5, 0.0, t.height - 1.0)
                         : (1 - (v - std::floor(v))) * t.height - 0.5;
  const double fx = x - std::floor(x), fy = y - std::floor(y);
  auto wrap = [clamp](long i, int n) {
    return static_cast<std::size_t>(clamp ? std::min<long>(i, n - 1) : ((i % n) + n) % n);
  };
  const long x0 = static_cast<long>(std::floor(x)), y0 = static_cast<long>(std::floor(y));
  const std::size_t xs[2] = {wrap(x0, t.width), wrap(x0 + 1, t.width)};
  const std::size_t ys[2] = {wrap(y0, t.height), wrap(y0 + 1, t.height)};
  const std::array<float, 256>& linear = LinearOfByte();
  Vec c{};
  for (int i = 0; i < 3; ++i) {
    auto at = [&](int a, int b) {
      return double(linear[t.srgb[(ys[b] * static_cast<std::size_t>(t.width) + xs[a]) * 3 + i]]);
    };
    c[i] = (1 - fy) * ((1 - fx) * at(0, 0) + fx * at(1, 0)) +
           fy * ((1 - fx) * at(0, 1) + fx * at(1, 1));
  }
  return c;
}

std::array<double, 3> MeshColor(const TexturedMesh& mesh, std::int32_t face, const Vec& bary) {
  const auto f = static_cast<std::size_t>(face);
  const std::int32_t material = mesh.face_material[f];
  const MeshMaterial* m =
      material >= 0 ? &mesh.materials[static_cast<std::size_t>(material)] : nullptr;
  if (m && m->texture >= 0) {
    const auto& uv = mesh.face_uv[f];
    const double u = bary[0] * uv[0] + bary[1] * uv[2] + bary[2] * uv[4];
    const double v = bary[0] * uv[1] + bary[1] * uv[3] + bary[2] * uv[5];
    return SampleTexture(mesh.textures[static_cast<std::size_t>(m->texture)],
                         u * m->uv_scale[0] + m->uv_offset[0], v * m->uv_scale[1] + m->uv_offset[1],
                         m->clamp);
  }
  if (!mesh.vertex_colors.empty()) {
    Vec c{};
    for (int k = 0; k < 3; ++k)
      for (int i = 0; i < 3; ++i)
        c[i] += bary[k] * mesh.vertex_colors[static_cast<std::size_t>(mesh.faces[f][k])][i];
    return c;
  }
  return m ? m->kd : Vec{1, 1, 1};
}

std::array<double, 3> FitMesh(const TexturedMesh& mesh, const Box& object,
                              const std::optional<std::array<double, 3>>& offset,
                              const std::string& name) {
  Box m{{1e300, 1e300, 1e300}, {-1e300, -1e300, -1e300}};
  for (const auto& f : mesh.faces)
    for (std::int32_t v : f)
      for (int i = 0; i < 3; ++i) {
        m.lo[i] = std::min(m.lo[i], mesh.vertices[static_cast<std::size_t>(v)][i]);
        m.hi[i] = std::max(m.hi[i], mesh.vertices[static_cast<std::size_t>(v)][i]);
      }
  Vec off{};
  if (offset) {
    off = *offset;
  } else {
    for (int i = 0; i < 2; ++i) off[i] = 0.5 * (object.lo[i] + object.hi[i] - m.lo[i] - m.hi[i]);
    off[2] = object.floor - m.lo[2];  // on the object's floor: the bed, or a raft
  }
  auto tolerance = [](double a, double b) {
    return std::max(kMeshFitAbsolute, kMeshFitRelative * std::max(a, b));
  };
  const char* axis = "xyz";
  for (int i = 0; i < 2; ++i) {
    const double ms = m.hi[i] - m.lo[i], gs = object.hi[i] - object.lo[i];
    const double mc = 0.5 * (m.lo[i] + m.hi[i]) + off[i], gc = 0.5 * (object.lo[i] + object.hi[i]);
    if (std::abs(ms - gs) > tolerance(ms, gs) || std::abs(mc - gc) > tolerance(ms, gs))
      throw Error(fmt::format(
          "{}: the mesh does not match the G-code's object: {} from {:.2f} to {:.2f} mm placed, "
          "the G-code's from {:.2f} to {:.2f} mm (tolerance {:.2f} mm)",
          name, axis[i], m.lo[i] + off[i], m.hi[i] + off[i], object.lo[i], object.hi[i],
          tolerance(ms, gs)));
  }
  const double top = m.hi[2] + off[2];
  if (std::abs(top - object.hi[2]) > tolerance(m.hi[2] - m.lo[2], object.hi[2]))
    throw Error(fmt::format(
        "{}: the mesh does not match the G-code's object: its top is at z {:.2f} mm placed, the "
        "G-code's top layer at {:.2f} mm (tolerance {:.2f} mm)",
        name, top, object.hi[2], tolerance(m.hi[2] - m.lo[2], object.hi[2])));
  return off;
}

std::unique_ptr<ColorSource> MakeMeshSource(const std::string& rest, const Box& object,
                                            const std::string& spec) {
  std::string file = rest;
  std::optional<Vec> offset;
  if (const auto last = rest.rfind(':'); last != std::string::npos) {
    if (const auto o = ParseOffset(rest.substr(last + 1))) {
      offset = o;
      file = rest.substr(0, last);
    }
  }
  if (file.empty()) throw Error(fmt::format("--color {}: no mesh file given", spec));
  TexturedMesh mesh = LoadTexturedMesh(file);
  const Vec off = FitMesh(mesh, object, offset, file);
  return std::make_unique<MeshSource>(std::move(mesh), off);
}

}  // namespace fusedep
