// Tests for the print simulator: exactness of the chunked run, raster layout, colours, quantising.
#include "print/simulate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "color/color_space.h"
#include "color/gamut.h"
#include "color/materials.h"
#include "support/small_gamut.h"
#include "util/error.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;

// Random points on the simplex, Dirichlet(0.7): many near faces and vertices.
Mixtures RandomMixtures(std::size_t rows, int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::gamma_distribution<double> g(0.7, 1.0);
  Mixtures m(rows, n);
  for (std::size_t r = 0; r < rows; ++r) {
    double sum = 0;
    for (int i = 0; i < n; ++i) sum += m.w[r * n + i] = g(rng);
    for (int i = 0; i < n; ++i) m.w[r * n + i] /= sum;
  }
  return m;
}

// The colour of one mixture by the library's scalar reference path (double precision).
struct Colour {
  float srgb[3];
  float lab[3];
};
Colour ReferenceColour(const KubelkaMunk& km, const double* w) {
  const color::Vec3<double> lin = km.Reflectance(w);
  const color::Vec3<double> lab = color::LinearToLab(lin);
  Colour c{};
  for (int ch = 0; ch < 3; ++ch) {
    c.srgb[ch] = static_cast<float>(color::LinearToSrgb(lin[ch]));
    c.lab[ch] = static_cast<float>(lab[ch]);
  }
  return c;
}

// The serpentine order written out independently of Path: row r, column c is visited at this
// step (even rows left to right, odd rows right to left).
std::int64_t SerpentineStep(int width, int row, int col) {
  return std::int64_t{row} * width + (row % 2 == 0 ? col : width - 1 - col);
}

class SimulateTest : public testing::SmallGamutTest {};

TEST_F(SimulateTest, TrivialNozzleWithNaiveCommandsPrintsTheTargetExactly) {
  const Image image =
      ResizeToWidth(LoadImage(fs::path(FUSEDEP_SOURCE_DIR) / "data/samples/coffee.png"), 64);
  const GamutMapped mapped = gamut_->Map(image);
  const Path path = Path::Serpentine(mapped.width, mapped.height);
  Mixtures naive;
  naive.materials = mapped.mixtures.materials;
  naive.w = path.ToPathOrder(mapped.mixtures.w, naive.materials);
  NozzleParams instant;
  instant.xi = 1.0;  // no memory
  instant.delay = 0;
  const Canvas canvas = Simulate(path, naive, *km_, instant);
  ASSERT_EQ(canvas.width, mapped.width);
  ASSERT_EQ(canvas.height, mapped.height);
  // With xi = 1 the chamber is the command itself: 0 * previous + 1 * u.
  EXPECT_EQ(canvas.deposited.w, naive.w);
  ASSERT_EQ(canvas.srgb.size(), mapped.srgb.size());
  ASSERT_EQ(canvas.lab.size(), mapped.lab.size());
  double max_srgb = 0, max_lab = 0;
  for (std::size_t i = 0; i < canvas.srgb.size(); ++i) {
    max_srgb = std::max(max_srgb, double(std::abs(canvas.srgb[i] - mapped.srgb[i])));
    max_lab = std::max(max_lab, double(std::abs(canvas.lab[i] - mapped.lab[i])));
  }
  // The same colours up to the last float bit (the cube roots are computed differently).
  EXPECT_LE(max_srgb, 1.2e-7);
  EXPECT_LE(max_lab, 2e-5);
  // And print.png equals target.png.
  EXPECT_EQ(QuantizeSrgb(canvas.srgb, canvas.width, canvas.height).rgb,
            QuantizeSrgb(mapped.srgb, mapped.width, mapped.height).rgb);
}

TEST_F(SimulateTest, ChunkedParallelRunEqualsTheSequentialLoopBitForBit) {
  // Several chunks and a partial one; delays within a chunk and spanning chunk boundaries.
  const Path path = Path::Serpentine(203, 97);
  ASSERT_GT(path.steps(), 4 * kSimulateChunk);
  ASSERT_NE(path.steps() % kSimulateChunk, 0);
  const Mixtures u = RandomMixtures(static_cast<std::size_t>(path.steps()), 5, 11);
  for (const int delay : {0, 5, 4097, 9000}) {
    NozzleParams p;
    p.xi = 0.37;
    p.delay = delay;
    p.default_mixture = {0.1, 0.2, 0.3, 0.15, 0.25};
    // The sequential loop: the streaming nozzle, one command at a time.
    NozzleState state(p, 5);
    Mixtures sequential(u.rows(), 5);
    for (std::size_t t = 0; t < u.rows(); ++t) state.Step(&u.w[t * 5], &sequential.w[t * 5]);
    const Canvas one = Simulate(path, u, *km_, p, 1);
    EXPECT_EQ(one.deposited.w, sequential.w) << "delay " << delay;
    // Colours: the same function over the whole path at once, then reordered to the raster.
    std::vector<float> srgb(u.rows() * 3), lab(u.rows() * 3);
    MixtureColors(*km_, sequential.w, srgb, lab);
    EXPECT_EQ(one.srgb, path.ToRasterOrder(srgb, 3)) << "delay " << delay;
    EXPECT_EQ(one.lab, path.ToRasterOrder(lab, 3)) << "delay " << delay;
    for (const int threads : {2, 3, 8}) {
      const Canvas many = Simulate(path, u, *km_, p, threads);
      EXPECT_EQ(many.deposited.w, one.deposited.w) << threads << " threads, delay " << delay;
      EXPECT_EQ(many.srgb, one.srgb) << threads << " threads, delay " << delay;
      EXPECT_EQ(many.lab, one.lab) << threads << " threads, delay " << delay;
    }
  }
}

TEST_F(SimulateTest, EachPartIsTheSameWhicheverOthersAreComputed) {
  const Path path = Path::Serpentine(97, 89);  // several chunks, the last one partial
  const Mixtures u = RandomMixtures(static_cast<std::size_t>(path.steps()), 5, 17);
  const NozzleParams p;
  for (const int threads : {1, 2, 3}) {
    const Canvas all = Simulate(path, u, *km_, p, threads);
    const Canvas srgb = Simulate(path, u, *km_, p, threads, kSrgbOnly);
    EXPECT_EQ(srgb.srgb, all.srgb) << threads << " threads";
    EXPECT_TRUE(srgb.lab.empty());
    EXPECT_TRUE(srgb.deposited.w.empty());
    EXPECT_EQ(srgb.width, 97);
    EXPECT_EQ(srgb.height, 89);
    const Canvas lab = Simulate(path, u, *km_, p, threads, CanvasParts{false, false, true});
    EXPECT_EQ(lab.lab, all.lab) << threads << " threads";
    EXPECT_TRUE(lab.srgb.empty());
    const Canvas mixtures = Simulate(path, u, *km_, p, threads, CanvasParts{true, false, false});
    EXPECT_EQ(mixtures.deposited.w, all.deposited.w) << threads << " threads";
    EXPECT_TRUE(mixtures.srgb.empty() && mixtures.lab.empty());
  }
  // A reused canvas drops the parts no longer asked for.
  Canvas canvas = Simulate(path, u, *km_, p);
  Simulate(path, u, *km_, p, canvas, 2, kSrgbOnly);
  EXPECT_TRUE(canvas.lab.empty() && canvas.deposited.w.empty());
  EXPECT_EQ(canvas.srgb, Simulate(path, u, *km_, p).srgb);
}

TEST_F(SimulateTest, ReusedCanvasGivesTheSameResult) {
  const Path big = Path::Serpentine(90, 70), small = Path::Serpentine(13, 7);
  const Mixtures ub = RandomMixtures(static_cast<std::size_t>(big.steps()), 5, 3);
  const Mixtures us = RandomMixtures(static_cast<std::size_t>(small.steps()), 5, 4);
  const NozzleParams p;
  Canvas canvas;
  Simulate(big, ub, *km_, p, canvas);
  Simulate(small, us, *km_, p, canvas);  // shrinks and overwrites
  const Canvas fresh = Simulate(small, us, *km_, p);
  EXPECT_EQ(canvas.width, 13);
  EXPECT_EQ(canvas.height, 7);
  EXPECT_EQ(canvas.deposited.w, fresh.deposited.w);
  EXPECT_EQ(canvas.srgb, fresh.srgb);
  EXPECT_EQ(canvas.lab, fresh.lab);
}

TEST_F(SimulateTest, ColoursMatchTheScalarReference) {
  const Mixtures w = RandomMixtures(20000, 5, 5);
  std::vector<float> srgb(w.rows() * 3), lab(w.rows() * 3);
  MixtureColors(*km_, w.w, srgb, lab);
  std::size_t exact = 0;
  for (std::size_t r = 0; r < w.rows(); ++r) {
    const Colour ref = ReferenceColour(*km_, &w.w[r * 5]);
    for (int ch = 0; ch < 3; ++ch) {
      EXPECT_NEAR(srgb[r * 3 + ch], ref.srgb[ch], 1.2e-7) << r;
      EXPECT_NEAR(lab[r * 3 + ch], ref.lab[ch], 2e-5) << r;
      exact += (srgb[r * 3 + ch] == ref.srgb[ch]) + (lab[r * 3 + ch] == ref.lab[ch]);
    }
  }
  // Accurate to about a double ulp before rounding to float: almost every value is identical.
  EXPECT_GE(exact, w.rows() * 6 - 6);
  // Either output may be skipped; a wrong size is an error.
  std::vector<float> only(w.rows() * 3);
  MixtureColors(*km_, w.w, only, {});
  EXPECT_EQ(only, srgb);
  MixtureColors(*km_, w.w, {}, only);
  EXPECT_EQ(only, lab);
  std::vector<float> short_out(w.rows() * 3 - 1);
  EXPECT_THROW(MixtureColors(*km_, w.w, short_out, {}), Error);
}

TEST_F(SimulateTest, CanvasIsInRasterOrderOnAnAsymmetricImage) {
  const int width = 5, height = 3;
  const Path path = Path::Serpentine(width, height);
  // A distinct mixture per step: material 0 fades out, material 4 fades in.
  Mixtures u(static_cast<std::size_t>(path.steps()), 5);
  for (std::size_t t = 0; t < u.rows(); ++t) {
    const double f = static_cast<double>(t) / static_cast<double>(u.rows() - 1);
    u.w[t * 5 + 0] = 1.0 - f;
    u.w[t * 5 + 4] = f;
  }
  NozzleParams instant;
  instant.xi = 1.0;
  instant.delay = 0;
  const Canvas canvas = Simulate(path, u, *km_, instant);
  ASSERT_EQ(canvas.srgb.size(), std::size_t{width * height * 3});
  for (int row = 0; row < height; ++row)
    for (int col = 0; col < width; ++col) {
      const std::int64_t step = SerpentineStep(width, row, col);
      const Colour ref = ReferenceColour(*km_, &u.w[static_cast<std::size_t>(step) * 5]);
      const std::size_t px = static_cast<std::size_t>(row * width + col);
      for (int ch = 0; ch < 3; ++ch) {
        EXPECT_NEAR(canvas.srgb[px * 3 + ch], ref.srgb[ch], 1.2e-7) << row << "," << col;
        EXPECT_NEAR(canvas.lab[px * 3 + ch], ref.lab[ch], 2e-5) << row << "," << col;
      }
    }
}

TEST_F(SimulateTest, ConstantCommandGivesAFlatCanvasOfItsColour) {
  const Path path = Path::Serpentine(41, 29);
  const std::vector<double> c = {0.05, 0.4, 0.1, 0.15, 0.3};
  Mixtures u(static_cast<std::size_t>(path.steps()), 5);
  for (std::size_t t = 0; t < u.rows(); ++t)
    for (int i = 0; i < 5; ++i) u.w[t * 5 + i] = c[i];
  const Colour ref = ReferenceColour(*km_, c.data());
  // Nozzle primed with the same mixture: flat from the first pixel.
  NozzleParams primed;
  primed.default_mixture = c;
  const Canvas flat = Simulate(path, u, *km_, primed);
  for (std::size_t px = 0; px < u.rows(); ++px)
    for (int ch = 0; ch < 3; ++ch) {
      ASSERT_NEAR(flat.srgb[px * 3 + ch], ref.srgb[ch], 2e-7) << px;
      ASSERT_NEAR(flat.lab[px * 3 + ch], ref.lab[ch], 5e-5) << px;
    }
  // Default (uniform) chamber: flat once the start-up has washed out, (1 - xi)^k < 1e-12.
  const NozzleParams p;  // xi 0.6, delay 5
  const Canvas washed = Simulate(path, u, *km_, p);
  const std::int64_t settle = p.delay + 31;  // 0.4^31 ~ 5e-13
  for (std::int64_t t = settle; t < path.steps(); ++t) {
    const std::size_t px = static_cast<std::size_t>(path.PixelAt(t));
    for (int ch = 0; ch < 3; ++ch) ASSERT_NEAR(washed.srgb[px * 3 + ch], ref.srgb[ch], 2e-7) << t;
  }
  // Before it, the first pixel is the uniform mixture's colour, not c's.
  const std::vector<double> uniform(5, 0.2);
  const Colour first = ReferenceColour(*km_, uniform.data());
  EXPECT_NEAR(washed.srgb[0], first.srgb[0], 2e-7);
  EXPECT_GT(std::abs(washed.srgb[0] - ref.srgb[0]), 1e-3);
}

TEST_F(SimulateTest, StepResponseFollowsTheDelayedExponential) {
  // Command switches from pure material 0 to pure material 3 at step s0; the deposit's share of
  // material 3 is 0 until s0 + n, then 1 - (1 - xi)^(t - s0 - n + 1) (eq. 2 summed).
  const Path path = Path::Serpentine(30, 4);
  const std::int64_t s0 = 47;
  Mixtures u(static_cast<std::size_t>(path.steps()), 5);
  for (std::int64_t t = 0; t < path.steps(); ++t) u.w[t * 5 + (t < s0 ? 0 : 3)] = 1.0;
  NozzleParams p;
  p.xi = 0.6;
  p.delay = 5;
  p.default_mixture = {1, 0, 0, 0, 0};
  const Canvas canvas = Simulate(path, u, *km_, p);
  for (std::int64_t t = 0; t < path.steps(); ++t) {
    const double expected =
        t < s0 + p.delay ? 0.0 : 1.0 - std::pow(0.4, double(t - s0 - p.delay + 1));
    EXPECT_NEAR(canvas.deposited.w[t * 5 + 3], expected, 1e-12) << t;
    EXPECT_NEAR(canvas.deposited.w[t * 5 + 0], 1.0 - expected, 1e-12) << t;
  }
}

TEST_F(SimulateTest, RejectsMismatchedInput) {
  const Path path = Path::Serpentine(8, 8);
  const Mixtures u = RandomMixtures(64, 5, 1);
  const NozzleParams p;
  EXPECT_THROW(Simulate(path, RandomMixtures(63, 5, 1), *km_, p), Error);
  EXPECT_THROW(Simulate(path, RandomMixtures(64, 4, 1), *km_, p), Error);
  NozzleParams bad = p;
  bad.xi = 0.0;
  EXPECT_THROW(Simulate(path, u, *km_, bad), Error);
  bad = p;
  bad.delay = -1;
  EXPECT_THROW(Simulate(path, u, *km_, bad), Error);
  EXPECT_NO_THROW(Simulate(path, u, *km_, p));
}

TEST(SimulateQuantize, RoundsClampsAndMapsNanToZero) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<float> v = {0.0f, 1.0f, -0.25f, 1.5f,          0.2f,          100.0f / 255.0f,
                                nan,  0.5f, 0.999f, 1.4f / 255.0f, 1.6f / 255.0f, 254.4f / 255.0f};
  const Image image = QuantizeSrgb(v, 2, 2);
  EXPECT_EQ(image.width, 2);
  EXPECT_EQ(image.height, 2);
  const std::vector<std::uint8_t> expected = {0, 255, 0, 255, 51, 100, 0, 128, 255, 1, 2, 254};
  EXPECT_EQ(image.rgb, expected);
  EXPECT_THROW(QuantizeSrgb(v, 3, 2), Error);
  EXPECT_THROW(QuantizeSrgb({}, 0, 0), Error);
}

}  // namespace
}  // namespace fusedep
