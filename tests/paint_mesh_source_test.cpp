// The textured-mesh colour source: exact nearest surface point (against brute force), barycentric
// UV interpolation and texture lookup (against hand-computed values), Kd-only materials,
// placement on the G-code's box, the loader's errors, and meshes as exporters write them (texture
// paths from another machine, map_Kd options, per-vertex colours).
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "color/color_space.h"
#include "paint/color_source.h"
#include "paint/mesh_source.h"
#include "support/painted_gcode.h"
#include "support/temp_dir.h"
#include "util/error.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using Vec = std::array<double, 3>;

std::string MeshPath() {
  return testing::PaintData("tests/data/paint/textured-cylinder.obj").string();
}

double Dist2(const Vec& a, const Vec& b) {
  return (a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
         (a[2] - b[2]) * (a[2] - b[2]);
}

TEST(PaintMeshSource, ClosestPointOnATriangleIsNoFartherThanAnyPointOfIt) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-3, 3);
  for (int trial = 0; trial < 200; ++trial) {
    const Vec a{u(rng), u(rng), u(rng)}, b{u(rng), u(rng), u(rng)}, c{u(rng), u(rng), u(rng)};
    const Vec p{u(rng), u(rng), u(rng)};
    const TrianglePoint got = ClosestPointOnTriangle(p, a, b, c);
    EXPECT_NEAR(got.bary[0] + got.bary[1] + got.bary[2], 1.0, 1e-12);
    for (double w : got.bary) EXPECT_GE(w, -1e-12);
    double grid_min = 1e300;
    constexpr int kN = 80;
    for (int i = 0; i <= kN; ++i)
      for (int j = 0; i + j <= kN; ++j) {
        const double s = double(i) / kN, t = double(j) / kN;
        const Vec q{a[0] + s * (b[0] - a[0]) + t * (c[0] - a[0]),
                    a[1] + s * (b[1] - a[1]) + t * (c[1] - a[1]),
                    a[2] + s * (b[2] - a[2]) + t * (c[2] - a[2])};
        grid_min = std::min(grid_min, Dist2(p, q));
      }
    EXPECT_LE(got.distance2, grid_min + 1e-12);
    // The grid is within 6 / 80 of every point of the triangle (edges at most ~10.4 long).
    EXPECT_GE(std::sqrt(got.distance2), std::sqrt(grid_min) - 0.14);
  }
}

// Brute force over every triangle against the k-d tree, on random points around a mesh.
void CheckAgainstBruteForce(const TexturedMesh& mesh, const Vec& lo, const Vec& hi, int points) {
  const MeshNearest nearest(mesh);
  std::mt19937 rng(11);
  for (int n = 0; n < points; ++n) {
    Vec p{};
    for (int i = 0; i < 3; ++i) p[i] = std::uniform_real_distribution<double>(lo[i], hi[i])(rng);
    double best = 1e300;
    for (const auto& f : mesh.faces)
      best = std::min(best, ClosestPointOnTriangle(p, mesh.vertices[f[0]], mesh.vertices[f[1]],
                                                   mesh.vertices[f[2]])
                                .distance2);
    const MeshNearest::Hit hit = nearest.Nearest(p);
    ASSERT_GE(hit.face, 0);
    EXPECT_NEAR(hit.at.distance2, best, 1e-9 * (1 + best)) << n;
    EXPECT_NEAR(Dist2(hit.at.point, p), hit.at.distance2, 1e-9 * (1 + best));
  }
}

TEST(PaintMeshSource, NearestSurfacePointMatchesBruteForceOnTheTestMesh) {
  const TexturedMesh mesh = LoadTexturedMesh(MeshPath());
  EXPECT_EQ(mesh.faces.size(), 24u * 3 * 2 + 2 * 24);
  CheckAgainstBruteForce(mesh, {-14, -14, -3}, {14, 14, 15}, 2000);
}

TEST(PaintMeshSource, NearestSurfacePointMatchesBruteForceOnTrianglesOfEverySize) {
  // A soup of triangles from 0.01 mm to 40 mm: a few large ones among many small ones is where a
  // search by centroid alone goes wrong.
  TexturedMesh mesh;
  mesh.materials.push_back({"m", {1, 1, 1}, -1});
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> pos(-20, 20), unit(-1, 1);
  for (int f = 0; f < 400; ++f) {
    const double size =
        f % 50 == 0 ? 40 : std::pow(10.0, std::uniform_real_distribution<double>(-2, 0.5)(rng));
    const Vec c{pos(rng), pos(rng), pos(rng)};
    std::array<std::int32_t, 3> face{};
    for (int k = 0; k < 3; ++k) {
      face[k] = static_cast<std::int32_t>(mesh.vertices.size());
      mesh.vertices.push_back(
          {c[0] + size * unit(rng), c[1] + size * unit(rng), c[2] + size * unit(rng)});
    }
    mesh.faces.push_back(face);
    mesh.face_uv.push_back({});
    mesh.face_material.push_back(0);
  }
  CheckAgainstBruteForce(mesh, {-30, -30, -30}, {30, 30, 30}, 1000);
}

TEST(PaintMeshSource, UvInterpolationAndTextureLookupMatchHandComputedValues) {
  const TexturedMesh mesh = LoadTexturedMesh(MeshPath());
  ASSERT_EQ(mesh.textures.size(), 1u);
  ASSERT_EQ(mesh.textures[0].width, 8);
  // Face 0 joins side vertices (ring 0, segment 0), (ring 0, segment 1), (ring 1, segment 1),
  // with UVs (0, 0), (1/24, 0), (1/24, 1/3). At barycentric (0.2, 0.3, 0.5): u = 0.8 / 24 = 1/30,
  // v = 0.5 / 3 = 1/6. The texture's x = u * 8 - 0.5 = -0.2333: between pixel 7 (green, weight
  // 0.2333) and pixel 0 (red, 0.7667), wrapping; both rows around y = (1 - v) * 4 - 0.5 = 2.83
  // are the same colour.
  const double wg = 0.5 - 8.0 / 30, wr = 1 - wg;
  auto lin = [](int c) { return color::SrgbToLinear(c / 255.0); };
  const Vec red{lin(230), lin(30), lin(30)}, green{lin(30), lin(170), lin(70)};
  const Vec got = MeshColor(mesh, 0, {0.2, 0.3, 0.5});
  // 1e-5: the OBJ holds the UVs to 6 decimals (1/24 as 0.041667).
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(got[i], wr * red[i] + wg * green[i], 1e-5) << i;
  // At a pixel centre the texture gives that pixel; v up: pixel row 3 (the bottom) is v = 1/8.
  const Vec blue = SampleTexture(mesh.textures[0], 5.0 / 8, 1.0 / 8);
  EXPECT_NEAR(blue[2], lin(230), 1e-6);
  EXPECT_NEAR(blue[0], lin(30), 1e-6);
  // Wrapping: u + 1 and v - 2 are the same point of the image.
  const Vec a = SampleTexture(mesh.textures[0], 0.3, 0.7),
            b = SampleTexture(mesh.textures[0], 1.3, -1.3);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(a[i], b[i], 1e-6);
}

TEST(PaintMeshSource, AMaterialWithOnlyKdGivesKd) {
  const TexturedMesh mesh = LoadTexturedMesh(MeshPath());
  const MeshNearest nearest(mesh);
  const auto hit = nearest.Nearest({1, 2, 12.3});  // above the top cap
  const Vec c = MeshColor(mesh, hit.face, hit.at.bary);
  EXPECT_NEAR(c[0], 0.5, 1e-6);
  EXPECT_NEAR(c[1], 0.25, 1e-6);
  EXPECT_NEAR(c[2], 0.125, 1e-6);
}

TEST(PaintMeshSource, PlacementCentresInXyPutsTheBottomOnTheBedAndChecksSizes) {
  const TexturedMesh mesh = LoadTexturedMesh(MeshPath());
  // A slice of the cylinder at (100, 80): extrusion centre lines 0.2 mm inside, layers 0.2 to 12.
  const Box gcode{{90.2, 70.2, 0.2}, {109.8, 89.8, 12.0}};
  const Vec off = FitMesh(mesh, gcode, std::nullopt, "m.obj");
  EXPECT_NEAR(off[0], 100, 1e-9);
  EXPECT_NEAR(off[1], 80, 1e-9);
  EXPECT_NEAR(off[2], 0, 1e-9);
  EXPECT_NO_THROW(FitMesh(mesh, gcode, Vec{100.3, 79.8, 0}, "m.obj"));
  auto error = [&](const Box& box, std::optional<Vec> o) {
    try {
      FitMesh(mesh, box, o, "m.obj");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error({{90, 70, 0.2}, {115, 89.8, 12}}, std::nullopt).find("does not match"),
            std::string::npos);  // 5 mm wider
  EXPECT_NE(error({{90.2, 70.2, 0.2}, {109.8, 89.8, 20}}, std::nullopt).find("top"),
            std::string::npos);                                                     // 8 mm taller
  EXPECT_NE(error(gcode, Vec{0, 0, 0}).find("does not match"), std::string::npos);  // misplaced
}

class PaintMeshErrors : public ::testing::Test {
 protected:
  std::string Write(const std::string& name, const std::string& text) {
    std::ofstream(dir_ / name) << text;
    return (dir_ / name).string();
  }
  std::string Error(const std::string& obj) {
    try {
      LoadTexturedMesh(obj);
    } catch (const fusedep::Error& e) {
      return e.what();
    }
    return "";
  }
  testing::TempDir dir_;
};

TEST_F(PaintMeshErrors, MissingFilesAndMissingUvsAreOneLineErrors) {
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n";
  Write("tex.mtl", "newmtl t\nKd 1 1 1\nmap_Kd missing.png\n");
  const std::string no_texture =
      Write("a.obj", "mtllib tex.mtl\n" + tri + "usemtl t\nf 1/1 2/2 3/3\n");
  EXPECT_NE(Error(no_texture).find("missing.png"), std::string::npos) << Error(no_texture);
  const std::string no_mtl = Write("b.obj", "mtllib absent.mtl\n" + tri + "usemtl t\nf 1 2 3\n");
  EXPECT_NE(Error(no_mtl).find("MTL"), std::string::npos) << Error(no_mtl);
  EXPECT_NE(Error(no_mtl).find("absent.mtl"), std::string::npos) << Error(no_mtl);
  const std::string no_lib = Write("c.obj", tri + "f 1 2 3\n");
  EXPECT_NE(Error(no_lib).find("mtllib"), std::string::npos) << Error(no_lib);
  fs::copy_file(testing::PaintData("tests/data/paint/stripes.png"), dir_ / "stripes.png");
  Write("s.mtl", "newmtl t\nKd 1 1 1\nmap_Kd stripes.png\n");
  const std::string no_uv = Write("d.obj", "mtllib s.mtl\n" + tri + "usemtl t\nf 1 2 3\n");
  EXPECT_NE(Error(no_uv).find("no UVs"), std::string::npos) << Error(no_uv);
  const std::string no_usemtl = Write("e.obj", "mtllib s.mtl\n" + tri + "f 1/1 2/2 3/3\n");
  EXPECT_NE(Error(no_usemtl).find("no material"), std::string::npos) << Error(no_usemtl);
  EXPECT_NE(Error((dir_ / "none.obj").string()).find("none.obj"), std::string::npos);
  for (const std::string& obj : {no_texture, no_mtl, no_lib, no_uv, no_usemtl})
    EXPECT_EQ(Error(obj).find('\n'), std::string::npos) << Error(obj);
  // Through the colour source spec: a good mesh loads (with an offset) and colours a point.
  const Box box{{-9.8, -9.8, 0.2}, {9.8, 9.8, 12}};
  const auto s = MakeColorSource("mesh:" + MeshPath() + ":0,0,0", box);
  EXPECT_NEAR(s->At({0, 0, 12.5})[0], 0.5, 1e-6);
}

// An MTL written on Windows or on another machine names its texture by a path that does not exist
// here; the texture is found by its file name in the OBJ's folder, with a warning.
TEST_F(PaintMeshErrors, TexturePathsFromAnotherMachineAreFoundByName) {
  fs::copy_file(testing::PaintData("tests/data/paint/stripes.png"), dir_ / "stripes.png");
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n";
  Write("plain.mtl", "newmtl t\nmap_Kd stripes.png\n");
  const TexturedMesh plain = LoadTexturedMesh(
      Write("plain.obj", "mtllib plain.mtl\n" + tri + "usemtl t\nf 1/1 2/2 3/3\n"));
  EXPECT_TRUE(plain.warnings.empty());
  int k = 0;
  for (const char* path : {".\\stripes.png", "C:\\Users\\someone\\scan\\stripes.png",
                           "/home/someone/scan/stripes.png"}) {
    SCOPED_TRACE(path);
    const std::string n = std::to_string(k++);
    Write(n + ".mtl", std::string("newmtl t\nKd 0.8 0.8 0.8\nmap_Kd ") + path + "\n");
    const TexturedMesh m = LoadTexturedMesh(
        Write(n + ".obj", "mtllib " + n + ".mtl\n" + tri + "usemtl t\nf 1/1 2/2 3/3\n"));
    ASSERT_EQ(m.textures.size(), 1u);
    EXPECT_EQ(m.textures[0].srgb, plain.textures[0].srgb);
    ASSERT_EQ(m.warnings.size(), 1u);
    EXPECT_NE(m.warnings[0].find(std::string("texture '") + path +
                                 "' of material 't' read as 'stripes.png'"),
              std::string::npos)
        << m.warnings[0];
  }
  Write("x.mtl", "newmtl t\nmap_Kd .\\absent.png\n");
  const std::string absent = Write("x.obj", "mtllib x.mtl\n" + tri + "usemtl t\nf 1/1 2/2 3/3\n");
  EXPECT_NE(Error(absent).find("texture '.\\absent.png' of material 't' not found"),
            std::string::npos)
      << Error(absent);
}

// map_Kd -o and -s map a UV to u s + o before the lookup; -clamp on clamps it to [0, 1].
TEST_F(PaintMeshErrors, MapKdOffsetScaleAndClampMoveTheLookup) {
  fs::copy_file(testing::PaintData("tests/data/paint/stripes.png"), dir_ / "stripes.png");
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n";
  auto mesh = [&](const std::string& name, const std::string& options) {
    Write(name + ".mtl", "newmtl t\nmap_Kd " + options + " stripes.png\n");
    return LoadTexturedMesh(
        Write(name + ".obj", "mtllib " + name + ".mtl\n" + tri + "usemtl t\nf 1/1 2/2 3/3\n"));
  };
  const TexturedMesh offset = mesh("o", "-o 0.25 0 0"), scale = mesh("s", "-s 0.5 1 1"),
                     clamp = mesh("c", "-o 0.5 0 0 -clamp on"), plain = mesh("p", "");
  // At barycentric (0.8, 0.1, 0.1) of the triangle the UV is (0.1, 0.1).
  const Vec bary{0.8, 0.1, 0.1};
  auto expect = [](const Vec& got, const Vec& want) {  // textures hold floats
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(got[i], want[i], 1e-7);
  };
  expect(MeshColor(offset, 0, bary), SampleTexture(plain.textures[0], 0.35, 0.1));
  expect(MeshColor(scale, 0, bary), SampleTexture(plain.textures[0], 0.05, 0.1));
  // UV (0.8, 0.1) + 0.5 = 1.3: clamped to the right edge, the last band's green (30, 170, 70),
  // where wrapping would give u 0.3, between red and yellow.
  const Vec at_edge = MeshColor(clamp, 0, {0.1, 0.8, 0.1});
  expect(at_edge, {color::SrgbToLinear(30 / 255.0), color::SrgbToLinear(170 / 255.0),
                   color::SrgbToLinear(70 / 255.0)});
}

// Per-vertex colours (v x y z r g b, sRGB in [0, 1]) colour a mesh without materials, interpolated
// in linear light; a textured material still takes its texture, a Kd-only one the vertex colours.
TEST_F(PaintMeshErrors, VertexColoursAreAColourSource) {
  const std::string verts = "v 0 0 0 1 0 0\nv 1 0 0 0 0 1\nv 0 1 0 0.5 0.5 0.5\n";
  const TexturedMesh m = LoadTexturedMesh(Write("vc.obj", verts + "f 1 2 3\n"));
  ASSERT_EQ(m.vertex_colors.size(), 3u);
  auto expect = [](const Vec& got, const Vec& want) {
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(got[i], want[i], 1e-6) << i;
  };
  expect(MeshColor(m, 0, {1, 0, 0}), {1, 0, 0});
  // sRGB 0.5 is linear ((0.5 + 0.055) / 1.055)^2.4 = 0.2140411 (IEC 61966-2-1).
  expect(MeshColor(m, 0, {0, 0, 1}), {0.2140411, 0.2140411, 0.2140411});
  expect(MeshColor(m, 0, {0.5, 0.5, 0}), {0.5, 0, 0.5});  // linear light, not sRGB
  Write("kd.mtl", "newmtl k\nKd 0 1 0\n");
  const TexturedMesh kd =
      LoadTexturedMesh(Write("vk.obj", "mtllib kd.mtl\n" + verts + "usemtl k\nf 1 2 3\n"));
  expect(MeshColor(kd, 0, {1, 0, 0}), {1, 0, 0});
  // Through the colour source spec, placed with an offset.
  const auto s =
      MakeColorSource("mesh:" + (dir_ / "vc.obj").string() + ":0,0,0", Box{{0, 0, 0}, {1, 1, 0}});
  expect(s->At({0, 0, 0.1}), {1, 0, 0});
  // Some vertices without a colour, and no materials: nothing colours the mesh.
  const std::string some = Write("some.obj", "v 0 0 0 1 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_NE(Error(some).find("no vertex colours"), std::string::npos) << Error(some);
}

// Hostile meshes: numbers tinyobjloader reads as infinity or 0, files outside the mesh's folder,
// a FIFO, and a texture shared by several materials (each loaded it again: 4.29 GB for five).
TEST_F(PaintMeshErrors, HostileMeshesAreRefusedAndSharedTexturesLoadedOnce) {
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl k\nf 1 2 3\n";
  Write("k.mtl", "newmtl k\nKd 1 0 0\n");
  for (const char* v : {"v 1e999 0 0", "v nan nan nan", "v 0 inf 0", "v 1 2 3e7", "vt nan 0"}) {
    const std::string obj = Write("n.obj", "mtllib k.mtl\n" + std::string(v) + "\n" + tri);
    EXPECT_NE(Error(obj).find("is not a finite number within"), std::string::npos)
        << v << ": " << Error(obj);
    EXPECT_NE(Error(obj).find("line 2"), std::string::npos) << v;
  }
  // Named files stay in the naming file's folder: an MTL by '..' or an absolute path, a texture
  // by an absolute path.
  fs::create_directories(dir_ / "sub");
  std::ofstream(dir_ / "sub" / "m.obj") << "mtllib ../k.mtl\n" + tri;
  EXPECT_NE(Error((dir_ / "sub" / "m.obj").string()).find("inside the folder"), std::string::npos);
  const std::string zero = Write("z.obj", "mtllib /dev/zero\n" + tri);
  EXPECT_NE(Error(zero).find("inside the folder"), std::string::npos) << Error(zero);
  Write("shadow.mtl", "newmtl k\nKd 1 1 1\nmap_Kd /etc/hostname\n");
  const std::string shadow = Write("s.obj", "mtllib shadow.mtl\nvt 0 0\n" + tri);
  EXPECT_NE(Error(shadow).find("'/etc/hostname' is not a file inside the folder"),
            std::string::npos)
      << Error(shadow);
  // An MTL that is a FIFO is refused at once, not waited on.
  ASSERT_EQ(::mkfifo((dir_ / "fifo.mtl").c_str(), 0600), 0);
  const std::string fifo = Write("f.obj", "mtllib fifo.mtl\n" + tri);
  EXPECT_NE(Error(fifo).find("not a regular file"), std::string::npos) << Error(fifo);
  // Two materials on one texture file: one texture in memory.
  fs::copy_file(testing::PaintData("tests/data/paint/stripes.png"), dir_ / "stripes.png");
  Write("two.mtl", "newmtl a\nmap_Kd stripes.png\nnewmtl b\nmap_Kd ./stripes.png\n");
  const std::string two =
      Write("two.obj",
            "mtllib two.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"
            "usemtl a\nf 1/1 2/2 3/3\nusemtl b\nf 1/1 3/3 2/2\n");
  const TexturedMesh mesh = LoadTexturedMesh(two);
  ASSERT_EQ(mesh.materials.size(), 2u);
  EXPECT_EQ(mesh.textures.size(), 1u);
  EXPECT_EQ(mesh.materials[0].texture, mesh.materials[1].texture);
}

}  // namespace
}  // namespace fusedep
