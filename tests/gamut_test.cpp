// Tests of gamut inversion and mapping: accuracy in gamut, continuity of the table, minimum
// DeltaE out of gamut, determinism, and the on-disk cache (including corrupt files).
#include "color/gamut.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <optional>
#include <random>

#include "color/delta_e.h"
#include "support/gamut_checks.h"
#include "support/temp_dir.h"
#include "util/error.h"

namespace fusedep {
namespace {

using color::Vec3;

GamutOptions TestOptions() {
  GamutOptions o;
  o.grid = 17;  // small for test speed; the default is 33
  return o;
}

class GamutTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    materials_ = new Materials(LoadMaterials(DefaultMaterialsPath()));
    map_ = new GamutMap(GamutMap::Build(*materials_, TestOptions()));
  }
  static void TearDownTestSuite() {
    delete map_;
    delete materials_;
  }
  static Materials* materials_;
  static GamutMap* map_;
};
Materials* GamutTest::materials_ = nullptr;
GamutMap* GamutTest::map_ = nullptr;

std::vector<double> RandomMixture(std::mt19937& rng, int n) {
  std::gamma_distribution<double> g(0.7, 1.0);  // Dirichlet(0.7): many near faces and vertices
  std::vector<double> w(n);
  double s = 0;
  for (double& v : w) s += (v = g(rng));
  for (double& v : w) v /= s;
  return w;
}

TEST_F(GamutTest, ProjectionLandsOnSimplexAndIsNearest) {
  std::mt19937 rng(7);
  std::normal_distribution<double> nd(0.2, 0.6);
  for (int trial = 0; trial < 500; ++trial) {
    double v[5], p[5];
    for (double& x : v) x = nd(rng);
    std::copy(v, v + 5, p);
    ProjectToSimplex(p, 5);
    double s = 0, dist = 0;
    for (int i = 0; i < 5; ++i) {
      EXPECT_GE(p[i], 0.0);
      s += p[i];
      dist += (p[i] - v[i]) * (p[i] - v[i]);
    }
    EXPECT_NEAR(s, 1.0, 1e-12);
    // No random simplex point is nearer to v than its projection.
    for (int k = 0; k < 50; ++k) {
      const auto q = RandomMixture(rng, 5);
      double d = 0;
      for (int i = 0; i < 5; ++i) d += (q[i] - v[i]) * (q[i] - v[i]);
      EXPECT_GE(d, dist - 1e-12);
    }
    double again[5];
    std::copy(p, p + 5, again);
    ProjectToSimplex(again, 5);
    for (int i = 0; i < 5; ++i) EXPECT_NEAR(again[i], p[i], 1e-15);
  }
}

TEST_F(GamutTest, InGamutColoursInvertToDeltaEBelowHalf) {
  std::mt19937 rng(11);
  const KubelkaMunk& km = map_->km();
  double worst = 0, sum = 0;
  const int trials = 3000;
  for (int t = 0; t < trials; ++t) {
    const auto w = RandomMixture(rng, km.materials());
    const Vec3<double> lab = km.Lab(w.data());
    std::vector<double> x(km.materials());
    map_->InvertLab(lab, x.data());
    double s = 0;
    for (double v : x) {
      ASSERT_GE(v, 0.0);
      s += v;
    }
    ASSERT_NEAR(s, 1.0, 1e-9);
    const double de = color::DeltaE76(lab, km.Lab(x.data()));
    worst = std::max(worst, de);
    sum += de;
  }
  RecordProperty("worst_delta_e76", std::to_string(worst));
  std::printf("in-gamut inversion over %d random mixtures: mean DeltaE76 %.4f, worst %.4f\n",
              trials, sum / trials, worst);
  EXPECT_LT(worst, 0.5);
}

TEST_F(GamutTest, NeighbouringInGamutNodesGetNeighbouringMixtures) {
  // Continuity, stated two ways. (1) A bound: at the test grid (step 1/16 of each sRGB axis,
  // about 6 DeltaE76) no material's fraction changes by more than 0.5 between neighbouring
  // in-gamut nodes. The inverse is steep in places (where d(Lab)/dw is weak, e.g. yellow
  // against white in olive tones), so the bound is not small at this coarse step. (2) What makes
  // it continuity rather than a large Lipschitz constant: halving the step shrinks the worst
  // jump (a jump would stay the same size). Measured: 0.70 at grid 9, 0.48 at 17, 0.29 at 33,
  // 0.17 at 65. Out of gamut, minimum-DeltaE clipping onto a non-convex gamut has genuine ridges
  // (two boundary points equally near), so the statement is for in-gamut pairs.
  std::size_t pairs = 0, coarse_pairs = 0;
  const double fine = testing::WorstInGamutNeighbourJump(*map_, &pairs);
  GamutOptions coarse_options = TestOptions();
  coarse_options.grid = 9;
  const double coarse = testing::WorstInGamutNeighbourJump(
      GamutMap::Build(*materials_, coarse_options), &coarse_pairs);
  std::printf(
      "continuity: worst in-gamut neighbour jump %.4f at grid 17 (%zu pairs), %.4f at "
      "grid 9 (%zu pairs)\n",
      fine, pairs, coarse, coarse_pairs);
  EXPECT_GT(pairs, 1000u);
  EXPECT_LE(fine, 0.5);
  EXPECT_LE(fine, 0.75 * coarse);
}

TEST_F(GamutTest, OutOfGamutColoursMapNoFartherThanRandomMixtures) {
  const KubelkaMunk& km = map_->km();
  const std::vector<Vec3<double>> colours = {{1, 0, 0},       {0, 1, 0},      {0, 0, 1}, {0, 1, 1},
                                             {1, 0, 1},       {1, 1, 0},      {1, 1, 1}, {0, 0, 0},
                                             {0.2, 0.9, 0.3}, {0.9, 0.5, 0.1}};
  std::mt19937 rng(5);
  std::vector<std::vector<double>> random;
  for (int k = 0; k < 4000; ++k) random.push_back(RandomMixture(rng, km.materials()));
  for (const auto& srgb : colours) {
    const Vec3<double> lab = color::SrgbToLab(srgb);
    std::vector<double> w(km.materials());
    map_->Invert(srgb, w.data());
    const double mapped = color::DeltaE76(lab, km.Lab(w.data()));
    double best_random = 1e9;
    for (const auto& r : random)
      best_random = std::min(best_random, color::DeltaE76(lab, km.Lab(r.data())));
    EXPECT_LE(mapped, best_random + 1e-3) << "sRGB " << srgb[0] << " " << srgb[1] << " " << srgb[2];
  }
}

// An independent minimum-DeltaE76 search: every point of the simplex grid with step 1/steps,
// then a derivative-free pattern search (moves of mass h between pairs of materials, h halved
// down to 1e-7) from the best few grid points. Returns the lowest DeltaE76 found.
double DenseSearchDeltaE(const KubelkaMunk& km, const Vec3<double>& lab, int steps) {
  const int n = km.materials();
  std::vector<std::pair<double, std::vector<double>>> grid;
  std::vector<int> k(static_cast<std::size_t>(n), 0);
  std::vector<double> w(static_cast<std::size_t>(n));
  // Enumerate compositions of `steps` into n parts (k[0..n-2] free, k[n-1] the rest).
  std::function<void(int, int)> rec = [&](int i, int left) {
    if (i == n - 1) {
      k[static_cast<std::size_t>(i)] = left;
      for (int j = 0; j < n; ++j) w[j] = static_cast<double>(k[j]) / steps;
      grid.emplace_back(color::DeltaE76(lab, km.Lab(w.data())), w);
      return;
    }
    for (int v = 0; v <= left; ++v) {
      k[static_cast<std::size_t>(i)] = v;
      rec(i + 1, left - v);
    }
  };
  rec(0, steps);
  std::sort(grid.begin(), grid.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  double best = grid.front().first;
  for (std::size_t start = 0; start < std::min<std::size_t>(5, grid.size()); ++start) {
    std::vector<double> x = grid[start].second;
    double fx = grid[start].first;
    for (double h = 0.5 / steps; h > 1e-7; h /= 2) {
      for (bool improved = true; improved;) {
        improved = false;
        for (int a = 0; a < n; ++a)
          for (int b = 0; b < n; ++b) {
            if (a == b || x[b] <= 0) continue;
            const double m = std::min(h, x[b]);
            x[a] += m;
            x[b] -= m;
            const double f = color::DeltaE76(lab, km.Lab(x.data()));
            if (f < fx - 1e-12) {
              fx = f;
              improved = true;
            } else {
              x[a] -= m;
              x[b] += m;
            }
          }
      }
    }
    best = std::min(best, fx);
  }
  return best;
}

// Against the dense search the inverse leaves at most a few hundredths of DeltaE76, in gamut
// (where both are near 0) and out of it (minimum-DeltaE clipping).
TEST_F(GamutTest, InverseMatchesADenseSimplexSearchWithLocalRefinement) {
  const KubelkaMunk& km = map_->km();
  const std::vector<Vec3<double>> colours = {
      {1, 0, 0},       {0, 1, 0},       {0, 0, 1},      {0, 1, 1},       {1, 0, 1},
      {1, 1, 0},       {1, 1, 1},       {0, 0, 0},      {0.2, 0.9, 0.3}, {0.9, 0.5, 0.1},
      {0.5, 0.5, 0.5}, {0.3, 0.4, 0.6}, {0.8, 0.7, 0.6}};
  double worst = -1;
  for (const auto& srgb : colours) {
    const Vec3<double> lab = color::SrgbToLab(srgb);
    std::vector<double> w(km.materials());
    map_->Invert(srgb, w.data());
    const double mapped = color::DeltaE76(lab, km.Lab(w.data()));
    const double dense = DenseSearchDeltaE(km, lab, 20);
    worst = std::max(worst, mapped - dense);
    EXPECT_LE(mapped, dense + 0.03) << "sRGB " << srgb[0] << " " << srgb[1] << " " << srgb[2]
                                    << ": inverse " << mapped << ", dense search " << dense;
  }
  std::printf("dense search: the inverse is at most %.4f DeltaE76 behind it\n", worst);
}

// The metamer choice: a colour made by a known mixture w0 is inverted to the most evenly mixed
// member of its family, so the inverse is never farther from the uniform mixture than w0 (up to
// the small colour gap the selection term trades for it), and it makes the colour.
TEST_F(GamutTest, InverseIsTheMostEvenlyMixedMetamer) {
  const KubelkaMunk& km = map_->km();
  const int n = km.materials();
  std::mt19937 rng(17);
  std::gamma_distribution<double> g(2.0, 1.0);  // interior mixtures: in gamut, not at a face
  int strictly_more_even = 0;
  for (int trial = 0; trial < 150; ++trial) {
    std::vector<double> w0(static_cast<std::size_t>(n));
    double s = 0;
    for (double& v : w0) s += (v = g(rng));
    for (double& v : w0) v /= s;
    const Vec3<double> lab = km.Lab(w0.data());
    std::vector<double> w(static_cast<std::size_t>(n));
    map_->InvertLab(lab, w.data());
    double d0 = 0, d = 0;
    for (int i = 0; i < n; ++i) {
      d0 += std::pow(w0[i] - 1.0 / n, 2);
      d += std::pow(w[i] - 1.0 / n, 2);
    }
    EXPECT_LT(color::DeltaE76(lab, km.Lab(w.data())), 0.1) << "trial " << trial;
    EXPECT_LE(std::sqrt(d), std::sqrt(d0) + 2e-3) << "trial " << trial;
    strictly_more_even += std::sqrt(d) < std::sqrt(d0) - 1e-2;
  }
  EXPECT_GT(strictly_more_even, 75) << "a random member is rarely the most even one";
}

// The cache folder: $FUSEDEP_CACHE_DIR, else $XDG_CACHE_HOME/fusedep, else
// $HOME/.cache/fusedep, else the temporary directory's fusedep-cache (an empty value is unset).
TEST(GamutCacheDir, FollowsTheDocumentedOrder) {
  const char* names[] = {"FUSEDEP_CACHE_DIR", "XDG_CACHE_HOME", "HOME"};
  std::vector<std::optional<std::string>> saved;
  for (const char* name : names) {
    const char* v = std::getenv(name);
    saved.push_back(v ? std::optional<std::string>(v) : std::nullopt);
  }
  ::setenv("FUSEDEP_CACHE_DIR", "/a/fusedep-dir", 1);
  ::setenv("XDG_CACHE_HOME", "/b/xdg", 1);
  ::setenv("HOME", "/c/home", 1);
  EXPECT_EQ(DefaultCacheDir(), std::filesystem::path("/a/fusedep-dir"));
  ::setenv("FUSEDEP_CACHE_DIR", "", 1);
  EXPECT_EQ(DefaultCacheDir(), std::filesystem::path("/b/xdg/fusedep"));
  ::unsetenv("FUSEDEP_CACHE_DIR");
  EXPECT_EQ(DefaultCacheDir(), std::filesystem::path("/b/xdg/fusedep"));
  ::setenv("XDG_CACHE_HOME", "", 1);
  EXPECT_EQ(DefaultCacheDir(), std::filesystem::path("/c/home/.cache/fusedep"));
  ::unsetenv("XDG_CACHE_HOME");
  ::unsetenv("HOME");
  EXPECT_EQ(DefaultCacheDir(), std::filesystem::temp_directory_path() / "fusedep-cache");
  for (std::size_t i = 0; i < saved.size(); ++i) {
    if (saved[i])
      ::setenv(names[i], saved[i]->c_str(), 1);
    else
      ::unsetenv(names[i]);
  }
}

TEST_F(GamutTest, RefinementNeverIncreasesTheObjective) {
  std::mt19937 rng(3);
  const KubelkaMunk& km = map_->km();
  const double lambda = 1.0;
  for (int t = 0; t < 200; ++t) {
    auto w = RandomMixture(rng, km.materials());
    const Vec3<double> target = km.Lab(RandomMixture(rng, km.materials()).data());
    const double c = 1.0 / km.materials();
    auto energy = [&](const std::vector<double>& x) {
      const Vec3<double> l = km.Lab(x.data());
      double e = 0;
      for (int k = 0; k < 3; ++k) e += (l[k] - target[k]) * (l[k] - target[k]);
      for (double v : x) e += lambda * (v - c) * (v - c);
      return e;
    };
    double prev = energy(w);
    for (int it = 0; it < 5; ++it) {
      const double e = RefineInverse(km, target, lambda, 1, w.data());
      EXPECT_LE(e, prev + 1e-12);
      EXPECT_NEAR(e, energy(w), 1e-9 * (1 + e));
      prev = e;
    }
  }
}

TEST_F(GamutTest, BuildIsDeterministic) {
  const GamutMap again = GamutMap::Build(*materials_, TestOptions());
  ASSERT_EQ(again.table().size(), map_->table().size());
  EXPECT_EQ(0, std::memcmp(again.table().data(), map_->table().data(),
                           again.table().size() * sizeof(float)));
}

TEST_F(GamutTest, InterpolationIsExactAtNodes) {
  const int g = map_->grid(), n = map_->km().materials();
  for (std::size_t idx : {std::size_t(0), std::size_t(1234), std::size_t(g * g * g - 1)}) {
    const Vec3<double> srgb{double(idx / (g * g)) / (g - 1), double(idx / g % g) / (g - 1),
                            double(idx % g) / (g - 1)};
    std::vector<double> w(n);
    map_->Interpolate(srgb, w.data());
    for (int m = 0; m < n; ++m) EXPECT_NEAR(w[m], map_->table()[idx * n + m], 1e-6);
  }
}

TEST_F(GamutTest, MapSolvesEachColourLikeInvert) {
  Image img;
  img.width = 7;
  img.height = 3;
  std::mt19937 rng(9);
  for (int p = 0; p < 21 * 3; ++p) img.rgb.push_back(static_cast<std::uint8_t>(rng() & 255));
  img.rgb[3] = img.rgb[0], img.rgb[4] = img.rgb[1], img.rgb[5] = img.rgb[2];  // a repeat
  const GamutMapped m = map_->Map(img, 2);
  ASSERT_EQ(m.mixtures.rows(), 21u);
  for (std::size_t p = 0; p < 21; ++p) {
    std::vector<double> w(5);
    map_->Invert({img.rgb[3 * p] / 255.0, img.rgb[3 * p + 1] / 255.0, img.rgb[3 * p + 2] / 255.0},
                 w.data());
    for (int i = 0; i < 5; ++i) EXPECT_DOUBLE_EQ(m.mixtures.row(p)[i], w[i]);
    const Vec3<double> lab = map_->km().Lab(w.data());
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(m.lab[3 * p + c], lab[c], 1e-3);
  }
}

TEST_F(GamutTest, CacheBuildsThenLoadsTheSameTable) {
  testing::TempDir dir;
  GamutCacheInfo info;
  const GamutMap built = GamutMap::LoadOrBuild(*materials_, TestOptions(), dir.path(), {}, &info);
  EXPECT_EQ(info.status, GamutCacheInfo::Status::kBuilt);
  EXPECT_TRUE(std::filesystem::exists(info.file));
  const GamutMap loaded = GamutMap::LoadOrBuild(*materials_, TestOptions(), dir.path(), {}, &info);
  EXPECT_EQ(info.status, GamutCacheInfo::Status::kLoaded);
  EXPECT_EQ(loaded.table(), built.table());
  EXPECT_EQ(loaded.table(), map_->table());
}

TEST_F(GamutTest, CorruptCacheIsRebuiltNotTrusted) {
  testing::TempDir dir;
  GamutCacheInfo info;
  GamutMap::LoadOrBuild(*materials_, TestOptions(), dir.path(), {}, &info);
  const std::filesystem::path file = info.file;
  const std::string good = [&] {
    std::ifstream in(file, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }();
  auto write = [&](const std::string& bytes) {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  };
  std::string flipped = good;
  flipped[flipped.size() / 2] ^= 0x40;
  std::string magic = good;
  magic[0] = 'X';
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"truncated", good.substr(0, good.size() / 3)},
      {"flipped byte", flipped},
      {"bad magic", magic},
      {"empty", ""}};
  for (const auto& [what, bytes] : cases) {
    write(bytes);
    EXPECT_THROW(GamutMap::Load(file, *materials_, TestOptions()), Error) << what;
    const GamutMap map = GamutMap::LoadOrBuild(*materials_, TestOptions(), dir.path(), {}, &info);
    EXPECT_EQ(info.status, GamutCacheInfo::Status::kRebuiltInvalid) << what;
    EXPECT_FALSE(info.note.empty()) << what;
    EXPECT_EQ(map.table(), map_->table()) << what;
    // The rebuilt table was written back and is valid again.
    EXPECT_NO_THROW(GamutMap::Load(file, *materials_, TestOptions())) << what;
  }
}

TEST_F(GamutTest, CacheKeyDependsOnMaterialsAndOptions) {
  const std::uint64_t base = GamutMap::CacheKey(*materials_, TestOptions());
  GamutOptions other = TestOptions();
  other.grid = 9;
  EXPECT_NE(base, GamutMap::CacheKey(*materials_, other));
  other = TestOptions();
  other.regularization = 2.0;
  EXPECT_NE(base, GamutMap::CacheKey(*materials_, other));
  Materials changed = *materials_;
  changed.hash ^= 1;
  EXPECT_NE(base, GamutMap::CacheKey(changed, TestOptions()));
  // A table saved for other materials is refused by Load.
  testing::TempDir dir;
  const std::filesystem::path file = dir / "t.lut";
  map_->Save(file);
  EXPECT_THROW(GamutMap::Load(file, changed, TestOptions()), Error);
}

TEST_F(GamutTest, InvalidOptionsAreRejected) {
  GamutOptions o = TestOptions();
  o.grid = 1;
  EXPECT_THROW(GamutMap::Build(*materials_, o), Error);
  o = TestOptions();
  o.regularization = -1;
  EXPECT_THROW(GamutMap::Build(*materials_, o), Error);
}

}  // namespace
}  // namespace fusedep
