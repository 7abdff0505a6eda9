// Tests for CIEDE76 and CIEDE2000 against Sharma, Wu and Dalal's published test data.
#include "color/delta_e.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "util/error.h"

namespace fusedep::color {
namespace {

struct SharmaPair {
  int id = 0;
  Vec3<double> lab1, lab2;
  double de00 = 0.0;
};

// tests/data/ciede2000-sharma-2005.tsv: '#' comment lines, then one tab-separated pair a line.
std::vector<SharmaPair> LoadSharmaPairs() {
  const std::string path =
      std::string(FUSEDEP_SOURCE_DIR) + "/tests/data/ciede2000-sharma-2005.tsv";
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open test data");
  std::vector<SharmaPair> pairs;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    SharmaPair p;
    ss >> p.id >> p.lab1[0] >> p.lab1[1] >> p.lab1[2] >> p.lab2[0] >> p.lab2[1] >> p.lab2[2] >>
        p.de00;
    if (!ss) throw Error(path + ": bad line: " + line);
    pairs.push_back(p);
  }
  return pairs;
}

TEST(DeltaE2000, MatchesSharmaWuDalalTestData) {
  const std::vector<SharmaPair> pairs = LoadSharmaPairs();
  ASSERT_EQ(pairs.size(), 34u);
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    const SharmaPair& p = pairs[i];
    EXPECT_EQ(p.id, static_cast<int>(i) + 1);
    // The published values have 4 decimals, so agreement to their rounding (5e-5) is the most
    // that can be asked (measured maximum 4.95e-5); 1e-4 leaves room for that rounding.
    EXPECT_NEAR(DeltaE2000(p.lab1, p.lab2), p.de00, 1e-4) << "pair " << p.id;
  }
}

TEST(DeltaE2000, IsSymmetricOnSharmaPairs) {
  for (const SharmaPair& p : LoadSharmaPairs()) {
    // The hue-average and hue-difference rules of the formula are symmetric by construction;
    // only rounding in the arithmetic may differ.
    EXPECT_NEAR(DeltaE2000(p.lab1, p.lab2), DeltaE2000(p.lab2, p.lab1), 1e-12) << "pair " << p.id;
  }
}

TEST(DeltaE2000, IsZeroForIdenticalColours) {
  for (const SharmaPair& p : LoadSharmaPairs()) {
    EXPECT_EQ(DeltaE2000(p.lab1, p.lab1), 0.0) << "pair " << p.id;
    EXPECT_EQ(DeltaE2000(p.lab2, p.lab2), 0.0) << "pair " << p.id;
  }
  EXPECT_EQ(DeltaE2000({0, 0, 0}, {0, 0, 0}), 0.0);
  EXPECT_EQ(DeltaE2000({100, 0, 0}, {100, 0, 0}), 0.0);
}

TEST(DeltaE2000, NeutralLightnessDifference) {
  // For two neutrals (a = b = 0) only the lightness term remains: dE00 = |dL| / S_L with
  // S_L = 1 + 0.015 (Lbar - 50)^2 / sqrt(20 + (Lbar - 50)^2) (CIE 142-2001); at Lbar = 50, S_L = 1.
  EXPECT_NEAR(DeltaE2000({49, 0, 0}, {51, 0, 0}), 2.0, 1e-12);
  const double l50 = 400.0;  // Lbar = 70
  const double sl = 1.0 + 0.015 * l50 / std::sqrt(20.0 + l50);
  EXPECT_NEAR(DeltaE2000({69, 0, 0}, {71, 0, 0}), 2.0 / sl, 1e-12);
}

TEST(DeltaE76, KnownValues) {
  EXPECT_DOUBLE_EQ(DeltaE76(Vec3<double>{50, 0, 0}, Vec3<double>{50, 3, 4}), 5.0);
  EXPECT_DOUBLE_EQ(DeltaE76(Vec3<double>{10, 20, 30}, Vec3<double>{10 + 2, 20 + 3, 30 + 6}), 7.0);
  EXPECT_EQ(DeltaE76(Vec3<double>{1, 2, 3}, Vec3<double>{1, 2, 3}), 0.0);
  EXPECT_FLOAT_EQ(DeltaE76(Vec3<float>{0, 0, 0}, Vec3<float>{0, 3, -4}), 5.0f);
  EXPECT_DOUBLE_EQ(DeltaE76(Vec3<double>{0, 3, 4}, Vec3<double>{0, 0, 0}),
                   DeltaE76(Vec3<double>{0, 0, 0}, Vec3<double>{0, 3, 4}));
}

TEST(DeltaE, ArrayForms) {
  const std::vector<SharmaPair> pairs = LoadSharmaPairs();
  std::vector<float> lab1, lab2;
  for (const SharmaPair& p : pairs) {
    for (int c = 0; c < 3; ++c) {
      lab1.push_back(static_cast<float>(p.lab1[c]));
      lab2.push_back(static_cast<float>(p.lab2[c]));
    }
  }
  std::vector<float> de00(pairs.size()), de76(pairs.size());
  DeltaE2000(lab1, lab2, de00);
  DeltaE76(lab1, lab2, de76);
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    const Vec3<float> a{lab1[3 * i], lab1[3 * i + 1], lab1[3 * i + 2]};
    const Vec3<float> b{lab2[3 * i], lab2[3 * i + 1], lab2[3 * i + 2]};
    // The float form converts the float inputs to double and rounds the result once.
    EXPECT_EQ(de00[i], static_cast<float>(DeltaE2000(Vec3<double>{a[0], a[1], a[2]},
                                                     Vec3<double>{b[0], b[1], b[2]})))
        << i;
    // Rounding the inputs to float moves the result by at most 1.2e-6 (measured), except for
    // pairs 9-15, which sit on the 180-degree hue-difference discontinuity: b2 = 0.0010 of pair
    // 10 becomes 0.000999999975f and takes pair 11's branch (7.2195 instead of 7.1792).
    if (pairs[i].id < 9 || pairs[i].id > 15) {
      EXPECT_NEAR(de00[i], pairs[i].de00, 1e-4) << "pair " << pairs[i].id;
    }
    EXPECT_EQ(de76[i], DeltaE76(a, b)) << i;
  }
  // Large enough to take the OpenMP path of DeltaE2000.
  const std::size_t n = 20000;
  std::vector<float> big1(3 * n), big2(3 * n), out(n);
  for (std::size_t i = 0; i < n; ++i) {
    const SharmaPair& p = pairs[i % pairs.size()];
    for (int c = 0; c < 3; ++c) {
      big1[3 * i + c] = static_cast<float>(p.lab1[c]);
      big2[3 * i + c] = static_cast<float>(p.lab2[c]);
    }
  }
  DeltaE2000(big1, big2, out);
  for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(out[i], de00[i % pairs.size()]) << i;
}

TEST(DeltaE, ArrayFormsRejectMismatchedSizes) {
  std::vector<float> a(6), b(6), out1(1), out2(2), b3(3), a4(4);
  EXPECT_THROW(DeltaE76(a, b, out1), Error);
  EXPECT_THROW(DeltaE2000(a, b3, out2), Error);
  EXPECT_THROW(DeltaE2000(a4, a4, out1), Error);
  EXPECT_NO_THROW(DeltaE2000(a, b, out2));
}

}  // namespace
}  // namespace fusedep::color
