// Tests for print paths: the serpentine raster is a continuous, invertible pixel permutation.
#include "print/path.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <numeric>
#include <utility>
#include <vector>

#include "util/error.h"

namespace fusedep {
namespace {

const std::vector<std::pair<int, int>> kSizes = {{1, 1}, {1, 7}, {7, 1},  {2, 2}, {3, 4},
                                                 {4, 3}, {5, 5}, {16, 9}, {9, 16}};

TEST(Path, SerpentineVisitsEveryPixelOnce) {
  for (auto [w, h] : kSizes) {
    const Path p = Path::Serpentine(w, h);
    EXPECT_EQ(p.width(), w);
    EXPECT_EQ(p.height(), h);
    ASSERT_EQ(p.steps(), std::int64_t{w} * h);
    std::vector<int> seen(static_cast<std::size_t>(w) * h, 0);
    for (std::int64_t s = 0; s < p.steps(); ++s) {
      const std::int64_t px = p.PixelAt(s);
      ASSERT_GE(px, 0);
      ASSERT_LT(px, std::int64_t{w} * h);
      ++seen[static_cast<std::size_t>(px)];
      EXPECT_EQ(p.PixelAt(s), p.order()[static_cast<std::size_t>(s)]);
    }
    for (int c : seen) EXPECT_EQ(c, 1) << w << "x" << h;
  }
}

TEST(Path, SerpentineStepsAreFourNeighbours) {
  for (auto [w, h] : kSizes) {
    const Path p = Path::Serpentine(w, h);
    EXPECT_EQ(p.RowAt(0), 0);
    EXPECT_EQ(p.ColAt(0), 0);
    for (std::int64_t s = 1; s < p.steps(); ++s) {
      const int dr = std::abs(p.RowAt(s) - p.RowAt(s - 1));
      const int dc = std::abs(p.ColAt(s) - p.ColAt(s - 1));
      EXPECT_EQ(dr + dc, 1) << w << "x" << h << " step " << s;
    }
  }
}

TEST(Path, SerpentineRowDirections) {
  const int w = 6, h = 5;
  const Path p = Path::Serpentine(w, h);
  EXPECT_EQ(p.name(), "serpentine");
  for (int r = 0; r < h; ++r) {
    for (int k = 0; k < w; ++k) {
      const std::int64_t s = std::int64_t{r} * w + k;  // rows are visited in order, whole
      EXPECT_EQ(p.RowAt(s), r);
      EXPECT_EQ(p.ColAt(s), r % 2 == 0 ? k : w - 1 - k);
    }
  }
  // The turn at a row end stays in the same column: continuous flow through the turn.
  for (int r = 0; r + 1 < h; ++r) {
    const std::int64_t last = std::int64_t{r + 1} * w - 1;
    EXPECT_EQ(p.ColAt(last), p.ColAt(last + 1));
    EXPECT_EQ(p.ColAt(last), r % 2 == 0 ? w - 1 : 0);
  }
}

TEST(Path, StepAtInvertsPixelAt) {
  for (auto [w, h] : kSizes) {
    const Path p = Path::Serpentine(w, h);
    for (std::int64_t s = 0; s < p.steps(); ++s) EXPECT_EQ(p.StepAt(p.RowAt(s), p.ColAt(s)), s);
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) EXPECT_EQ(p.PixelAt(p.StepAt(r, c)), std::int64_t{r} * w + c);
  }
}

TEST(Path, ReorderRoundTrip) {
  const int w = 7, h = 4, stride = 3;
  const Path p = Path::Serpentine(w, h);
  std::vector<float> raster(static_cast<std::size_t>(w) * h * stride);
  std::iota(raster.begin(), raster.end(), 0.0f);
  const std::vector<float> along = p.ToPathOrder(raster, stride);
  ASSERT_EQ(along.size(), raster.size());
  // Step s holds the values of the pixel visited at s, channels kept together.
  for (std::int64_t s = 0; s < p.steps(); ++s)
    for (int c = 0; c < stride; ++c)
      EXPECT_EQ(along[s * stride + c], raster[p.PixelAt(s) * stride + c]);
  EXPECT_EQ(p.ToRasterOrder(along, stride), raster);
  // And the other way round.
  EXPECT_EQ(p.ToPathOrder(p.ToRasterOrder(raster, stride), stride), raster);
  // Stride 1 with integers; odd rows come out reversed.
  std::vector<int> ids(static_cast<std::size_t>(w) * h);
  std::iota(ids.begin(), ids.end(), 0);
  const std::vector<int> path_ids = p.ToPathOrder(ids, 1);
  EXPECT_EQ(path_ids[w], 2 * w - 1);
  EXPECT_EQ(path_ids[2 * w - 1], w);
  EXPECT_EQ(p.ToRasterOrder(path_ids, 1), ids);
}

TEST(Path, SingleRowAndSingleColumn) {
  const Path row = Path::Serpentine(5, 1);
  for (std::int64_t s = 0; s < 5; ++s) {
    EXPECT_EQ(row.RowAt(s), 0);
    EXPECT_EQ(row.ColAt(s), s);
  }
  const Path col = Path::Serpentine(1, 5);
  for (std::int64_t s = 0; s < 5; ++s) {
    EXPECT_EQ(col.RowAt(s), s);
    EXPECT_EQ(col.ColAt(s), 0);
  }
  const Path one = Path::Serpentine(1, 1);
  EXPECT_EQ(one.steps(), 1);
  EXPECT_EQ(one.StepAt(0, 0), 0);
}

TEST(Path, InvalidSizesThrow) {
  EXPECT_THROW(Path::Serpentine(0, 5), Error);
  EXPECT_THROW(Path::Serpentine(5, 0), Error);
  EXPECT_THROW(Path::Serpentine(-3, 4), Error);
  EXPECT_THROW(Path::Serpentine(4, -3), Error);
  EXPECT_THROW(Path::Serpentine(100000, 2), Error);  // over the image side limit
}

}  // namespace
}  // namespace fusedep
