// Tests for sRGB <-> linear <-> XYZ <-> CIELAB against Little CMS, published values and the
// standard.
#include "color/color_space.h"

#include <gtest/gtest.h>
#include <lcms2.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "color/delta_e.h"
#include "util/error.h"

namespace fusedep::color {
namespace {

// D65 white chromaticity and the sRGB primaries, IEC 61966-2-1:1999 table 1.
constexpr double kWhiteX = 0.3127, kWhiteY = 0.3290;
constexpr double kPrimaries[3][2] = {{0.64, 0.33}, {0.30, 0.60}, {0.15, 0.06}};

Mat3 Inverse(const Mat3& m) {
  const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                     m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                     m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  Mat3 inv{};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      // Cofactor of (j, i), by cyclic indices.
      const int r0 = (j + 1) % 3, r1 = (j + 2) % 3, c0 = (i + 1) % 3, c1 = (i + 2) % 3;
      inv[i][j] = (m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]) / det;
    }
  }
  return inv;
}

Mat3 Multiply(const Mat3& a, const Mat3& b) {
  Mat3 c{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) c[i][j] += a[i][k] * b[k][j];
  return c;
}

// The RGB -> XYZ matrix of a display with the sRGB primaries and the given white (Y = 1):
// columns are the primaries' XYZ (x/y, 1, z/y), each scaled so that RGB (1, 1, 1) is the white.
Mat3 RgbToXyzFromPrimaries(const Vec3<double>& white) {
  Mat3 p{};
  for (int c = 0; c < 3; ++c) {
    const double x = kPrimaries[c][0], y = kPrimaries[c][1];
    p[0][c] = x / y;
    p[1][c] = 1.0;
    p[2][c] = (1.0 - x - y) / y;
  }
  const Vec3<double> s = MatMul(Inverse(p), white);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) p[r][c] *= s[c];
  return p;
}

Vec3<double> WhiteFromChromaticity(double x, double y) { return {x / y, 1.0, (1.0 - x - y) / y}; }

TEST(ColorSpace, MatrixRederivedFromIecPrimariesAndWhite) {
  const Mat3 m = RgbToXyzFromPrimaries(WhiteFromChromaticity(kWhiteX, kWhiteY));
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(kLinearSrgbToXyz[r][c], m[r][c], 1e-15) << r << c;
  const Mat3 id = Multiply(kXyzToLinearSrgb, kLinearSrgbToXyz);
  const Mat3 id2 = Multiply(kLinearSrgbToXyz, kXyzToLinearSrgb);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(id[r][c], r == c ? 1.0 : 0.0, 1e-14) << r << c;
      EXPECT_NEAR(id2[r][c], r == c ? 1.0 : 0.0, 1e-14) << r << c;
    }
  }
}

TEST(ColorSpace, WhiteIsTheD65OfIec61966) {
  const Vec3<double> w = WhiteFromChromaticity(kWhiteX, kWhiteY);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(kD65White[i], w[i], 1e-15);
  const double sum = kD65White[0] + kD65White[1] + kD65White[2];
  EXPECT_NEAR(kD65White[0] / sum, kWhiteX, 1e-15);
  EXPECT_NEAR(kD65White[1] / sum, kWhiteY, 1e-15);
}

// The little CMS oracle. Its built-in sRGB profile is built from the same IEC primaries and the
// same D65 xy (0.3127, 0.3290), then Bradford-adapted to its D50 PCS. We undo that with lcms's
// own cmsAdaptToIlluminant (Bradford, D50 -> the same D65) and let cmsXYZ2Lab take the same
// D65 white as our code, so both sides follow one convention and only arithmetic differs.
class Lcms {
 public:
  Lcms() {
    srgb_ = cmsCreate_sRGBProfile();
    xyz_ = cmsCreateXYZProfile();
    to_xyz_ = cmsCreateTransform(srgb_, TYPE_RGB_DBL, xyz_, TYPE_XYZ_DBL,
                                 INTENT_RELATIVE_COLORIMETRIC, cmsFLAGS_NOOPTIMIZE);
    const cmsCIExyY white{kWhiteX, kWhiteY, 1.0};
    cmsxyY2XYZ(&d65_, &white);
  }
  ~Lcms() {
    if (to_xyz_) cmsDeleteTransform(to_xyz_);
    if (xyz_) cmsCloseProfile(xyz_);
    if (srgb_) cmsCloseProfile(srgb_);
  }
  Lcms(const Lcms&) = delete;
  Lcms& operator=(const Lcms&) = delete;

  bool ok() const { return to_xyz_ != nullptr; }
  const cmsCIEXYZ& d65() const { return d65_; }

  // sRGB in [0, 1] -> XYZ relative to D65 (Y = 1).
  Vec3<double> SrgbToXyz(const Vec3<double>& rgb) const {
    cmsCIEXYZ d50{}, d65{};
    cmsDoTransform(to_xyz_, rgb.data(), &d50, 1);
    cmsAdaptToIlluminant(&d65, cmsD50_XYZ(), &d65_, &d50);
    return {d65.X, d65.Y, d65.Z};
  }
  Vec3<double> XyzToLab(const Vec3<double>& xyz) const {
    const cmsCIEXYZ in{xyz[0], xyz[1], xyz[2]};
    cmsCIELab lab{};
    cmsXYZ2Lab(&d65_, &lab, &in);
    return {lab.L, lab.a, lab.b};
  }
  Vec3<double> LabToXyz(const Vec3<double>& lab) const {
    const cmsCIELab in{lab[0], lab[1], lab[2]};
    cmsCIEXYZ xyz{};
    cmsLab2XYZ(&d65_, &xyz, &in);
    return {xyz.X, xyz.Y, xyz.Z};
  }

 private:
  cmsHPROFILE srgb_ = nullptr;
  cmsHPROFILE xyz_ = nullptr;
  cmsHTRANSFORM to_xyz_ = nullptr;
  cmsCIEXYZ d65_{};
};

// Tolerance of our sRGB -> Lab against lcms on a 17^3 grid: DeltaE76 5e-5 (measured maximum
// 1.6e-5; XYZ agrees to 6.5e-8). The residual is lcms's float pipeline: a transform with double
// pixel formats still evaluates its curve and matrix stages in cmsFloat32Number (2^-24 ~ 6e-8
// relative), and a* = 500 (f(X) - f(Y)) amplifies that to ~1e-5. Nothing else differs: the
// in-memory built-in profile keeps its colorants and curve parameters in double (saving it as
// an ICC file and reopening it rounds them to s15Fixed16, which costs 7e-3 DeltaE76 on the
// same grid, so we do not), the white xy is the same, and the Bradford adaptation to D50 and
// back are inverses in double.
constexpr double kLcmsSrgbToLabTolerance = 5e-5;

TEST(ColorSpace, SrgbToLabAgreesWithLittleCms) {
  Lcms lcms;
  ASSERT_TRUE(lcms.ok());
  constexpr int kN = 17;
  double worst = 0.0, worst_xyz = 0.0;
  for (int r = 0; r < kN; ++r) {
    for (int g = 0; g < kN; ++g) {
      for (int b = 0; b < kN; ++b) {
        const Vec3<double> rgb{r / (kN - 1.0), g / (kN - 1.0), b / (kN - 1.0)};
        const Vec3<double> want_xyz = lcms.SrgbToXyz(rgb);
        const Vec3<double> want = lcms.XyzToLab(want_xyz);
        const Vec3<double> got = SrgbToLab(rgb);
        const Vec3<double> got_xyz = LinearToXyz(
            Vec3<double>{SrgbToLinear(rgb[0]), SrgbToLinear(rgb[1]), SrgbToLinear(rgb[2])});
        const double d = DeltaE76(got, want);
        EXPECT_LT(d, kLcmsSrgbToLabTolerance) << rgb[0] << " " << rgb[1] << " " << rgb[2];
        worst = std::max(worst, d);
        for (int i = 0; i < 3; ++i)
          worst_xyz = std::max(worst_xyz, std::abs(got_xyz[i] - want_xyz[i]));
      }
    }
  }
  EXPECT_LT(worst_xyz, 2e-7);
  RecordProperty("max_delta_e76_vs_lcms", std::to_string(worst));
}

TEST(ColorSpace, XyzToLabMatchesLittleCms) {
  Lcms lcms;
  std::mt19937_64 rng(20240611);
  std::uniform_real_distribution<double> u(0.0, 1.1);
  std::uniform_real_distribution<double> dark(0.0, 0.012);  // straddles (6/29)^3 = 0.008856
  for (int i = 0; i < 2000; ++i) {
    const bool d = i % 2 == 1;
    const Vec3<double> xyz{d ? dark(rng) : u(rng), d ? dark(rng) : u(rng), d ? dark(rng) : u(rng)};
    const Vec3<double> want = lcms.XyzToLab(xyz);
    const Vec3<double> got = XyzToLab(xyz);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], want[c], 1e-9) << i << " " << c;
    const Vec3<double> back = LabToXyz(got);
    const Vec3<double> want_back = lcms.LabToXyz(got);
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(back[c], want_back[c], 1e-12) << i << " " << c;
      EXPECT_NEAR(back[c], xyz[c], 1e-12) << i << " " << c;
    }
  }
}

// Published CIELAB of the sRGB primaries (B. Lindbloom, "CIE Color Calculator",
// brucelindbloom.com, sRGB, reference white D65; reproduced by many colour libraries):
//   red 53.2408 80.0925 67.2032, green 87.7347 -86.1827 83.1793, blue 32.2970 79.1875 -107.8602
// (often rounded to 53.24 80.09 67.20, 87.73 -86.18 83.18, 32.30 79.19 -107.86).
// Those tables use the ASTM E308 tabulated D65 white (0.95047, 1, 1.08883) rather than the
// white implied by xy (0.3127, 0.3290), Z = 1.089058; the small change in white moves L*, a*,
// b* of the primaries by up to 0.0073 (green b*). So: (1) with that white (for both the matrix
// derivation and Lab) our Lab formula reproduces the published values to their 4 decimals;
// (2) our own IEC convention stays within 0.01 of them.
struct Published {
  Vec3<double> rgb;
  Vec3<double> lab;
};
constexpr Published kPublished[] = {
    {{1, 0, 0}, {53.2408, 80.0925, 67.2032}},
    {{0, 1, 0}, {87.7347, -86.1827, 83.1793}},
    {{0, 0, 1}, {32.2970, 79.1875, -107.8602}},
};

TEST(ColorSpace, PrimariesMatchPublishedValuesInTheirConvention) {
  const Vec3<double> e308{0.95047, 1.0, 1.08883};
  const Mat3 m = RgbToXyzFromPrimaries(e308);
  for (const Published& p : kPublished) {
    Vec3<double> xyz = MatMul(m, p.rgb);
    // Rescale so that our D65-relative XyzToLab computes Lab relative to the E308 white.
    for (int i = 0; i < 3; ++i) xyz[i] *= kD65White[i] / e308[i];
    const Vec3<double> lab = XyzToLab(xyz);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(lab[c], p.lab[c], 5.1e-5) << c;
  }
}

TEST(ColorSpace, PrimariesWhiteAndBlackMatchPublishedValues) {
  for (const Published& p : kPublished) {
    const Vec3<double> lab = SrgbToLab(p.rgb);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(lab[c], p.lab[c], 0.01) << c;
  }
  const Vec3<double> white = SrgbToLab(Vec3<double>{1, 1, 1});
  EXPECT_NEAR(white[0], 100.0, 1e-12);
  EXPECT_NEAR(white[1], 0.0, 1e-12);
  EXPECT_NEAR(white[2], 0.0, 1e-12);
  const Vec3<double> black = SrgbToLab(Vec3<double>{0, 0, 0});
  // 116 * double(4/29) - 16 is -2.2e-16, not exactly 0.
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(black[c], 0.0, 1e-12);
  // Greys are neutral.
  for (double v : {0.01, 0.2, 0.5, 0.8}) {
    const Vec3<double> g = SrgbToLab(Vec3<double>{v, v, v});
    EXPECT_NEAR(g[1], 0.0, 1e-12);
    EXPECT_NEAR(g[2], 0.0, 1e-12);
  }
  // Float forms agree.
  const Vec3<float> wf = SrgbToLab(Vec3<float>{1, 1, 1});
  EXPECT_NEAR(wf[0], 100.0f, 1e-4f);
  EXPECT_NEAR(wf[1], 0.0f, 1e-4f);
  EXPECT_NEAR(wf[2], 0.0f, 1e-4f);
}

TEST(ColorSpace, RoundTripSrgbLabSrgb) {
  constexpr int kN = 33;
  for (int r = 0; r < kN; ++r) {
    for (int g = 0; g < kN; ++g) {
      for (int b = 0; b < kN; ++b) {
        const Vec3<double> rgb{r / (kN - 1.0), g / (kN - 1.0), b / (kN - 1.0)};
        const Vec3<double> back = LabToSrgb(SrgbToLab(rgb));
        for (int c = 0; c < 3; ++c) ASSERT_NEAR(back[c], rgb[c], 1e-12) << r << g << b;
        const Vec3<float> rgbf{float(rgb[0]), float(rgb[1]), float(rgb[2])};
        const Vec3<float> backf = LabToSrgb(SrgbToLab(rgbf));
        for (int c = 0; c < 3; ++c) ASSERT_NEAR(backf[c], rgbf[c], 2e-5f) << r << g << b;
      }
    }
  }
}

TEST(ColorSpace, TransferFunctionEndpointsAndContinuity) {
  EXPECT_EQ(SrgbToLinear(0.0), 0.0);
  EXPECT_NEAR(SrgbToLinear(1.0), 1.0, 1e-15);
  EXPECT_EQ(LinearToSrgb(0.0), 0.0);
  EXPECT_NEAR(LinearToSrgb(1.0), 1.0, 1e-15);
  // IEC 61966-2-1 rounds its constants (0.04045, 12.92, 0.0031308), so the two pieces meet
  // only approximately: the decoding pieces differ by 2.3e-9 at 0.04045, the encoding pieces by
  // 2.9e-8 at 0.0031308. Check both sides of each breakpoint against both formulas.
  const double s = 0.04045;
  EXPECT_NEAR(s / 12.92, std::pow((s + 0.055) / 1.055, 2.4), 5e-9);
  EXPECT_NEAR(SrgbToLinear(std::nextafter(s, 0.0)), SrgbToLinear(std::nextafter(s, 1.0)), 5e-9);
  const double l = 0.0031308;
  EXPECT_NEAR(LinearToSrgb(std::nextafter(l, 0.0)), LinearToSrgb(std::nextafter(l, 1.0)), 5e-8);
  // Monotone through the breakpoints.
  for (double x = s - 1e-4; x < s + 1e-4; x += 1e-6)
    EXPECT_LT(SrgbToLinear(x), SrgbToLinear(x + 1e-6)) << x;
  for (double x = l - 1e-5; x < l + 1e-5; x += 1e-7)
    EXPECT_LT(LinearToSrgb(x), LinearToSrgb(x + 1e-7)) << x;
  // The CIELAB f(t) is continuous with continuous slope at (6/29)^3.
  const double t = kLabDelta * kLabDelta * kLabDelta;
  EXPECT_NEAR(LabF(std::nextafter(t, 0.0)), LabF(std::nextafter(t, 1.0)), 1e-15);
  EXPECT_NEAR(LabF(t), kLabDelta, 1e-15);
  EXPECT_NEAR(LabFPrime(std::nextafter(t, 0.0)), LabFPrime(std::nextafter(t, 1.0)), 1e-9);
  EXPECT_NEAR(LabFInverse(std::nextafter(kLabDelta, 0.0)),
              LabFInverse(std::nextafter(kLabDelta, 1.0)), 1e-15);
  // Inverses of each other across the whole range.
  for (double x = 0.0; x <= 1.0; x += 1.0 / 1024) {
    EXPECT_NEAR(LinearToSrgb(SrgbToLinear(x)), x, 1e-12) << x;
    EXPECT_NEAR(LabFInverse(LabF(x)), x, 1e-14) << x;
  }
}

std::vector<float> GridTriples(int n) {
  std::vector<float> v;
  for (int r = 0; r < n; ++r)
    for (int g = 0; g < n; ++g)
      for (int b = 0; b < n; ++b) {
        v.push_back(r / (n - 1.0f));
        v.push_back(g / (n - 1.0f));
        v.push_back(b / (n - 1.0f));
      }
  return v;
}

Vec3<float> At(const std::vector<float>& v, std::size_t i) {
  return {v[3 * i], v[3 * i + 1], v[3 * i + 2]};
}

TEST(ColorSpace, ArrayFormsEqualScalarForms) {
  const std::vector<float> in = GridTriples(9);
  const std::size_t n = in.size() / 3;
  std::vector<float> lin(in.size()), enc(in.size()), lab(in.size()), lab2(in.size()),
      back(in.size());
  SrgbToLinear(in, lin);
  LinearToSrgb(lin, enc);
  SrgbToLab(in, lab);
  LinearToLab(lin, lab2);
  LabToSrgb(lab, back);
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3<float> s = At(in, i);
    const Vec3<float> l{SrgbToLinear(s[0]), SrgbToLinear(s[1]), SrgbToLinear(s[2])};
    const Vec3<float> e{LinearToSrgb(l[0]), LinearToSrgb(l[1]), LinearToSrgb(l[2])};
    const Vec3<float> lb = SrgbToLab(s);
    const Vec3<float> lb2 = LinearToLab(l);
    const Vec3<float> bk = LabToSrgb(lb);
    for (int c = 0; c < 3; ++c) {
      EXPECT_EQ(lin[3 * i + c], l[c]) << i;
      EXPECT_EQ(enc[3 * i + c], e[c]) << i;
      EXPECT_EQ(lab[3 * i + c], lb[c]) << i;
      EXPECT_EQ(lab2[3 * i + c], lb2[c]) << i;
      EXPECT_EQ(back[3 * i + c], bk[c]) << i;
    }
  }
  // In place (in and out alias).
  std::vector<float> inplace = in;
  SrgbToLab(inplace, inplace);
  EXPECT_EQ(inplace, lab);
  // Big enough to take the OpenMP path.
  const std::vector<float> big = GridTriples(48);  // 110592 triples
  std::vector<float> big_lab(big.size());
  SrgbToLab(big, big_lab);
  for (std::size_t i = 0; i < big.size() / 3; i += 97) {
    const Vec3<float> lb = SrgbToLab(At(big, i));
    for (int c = 0; c < 3; ++c) EXPECT_EQ(big_lab[3 * i + c], lb[c]) << i;
  }
}

TEST(ColorSpace, ArrayFormsRejectPartialTriples) {
  std::vector<float> four(4), three(3), six(6);
  EXPECT_THROW(SrgbToLab(four, four), Error);
  EXPECT_THROW(SrgbToLab(three, six), Error);
  EXPECT_THROW(LinearToSrgb(six, three), Error);
  std::vector<float> none;
  EXPECT_NO_THROW(SrgbToLab(none, none));
}

// Central differences with step h have error ~ h^2 f''' / 6; with h = 1e-5 on colours of order
// 1 that is ~1e-10 relative, far below the 1e-6 asked for, and rounding is ~1e-16 / h = 1e-11.
void CheckJacobian(const Vec3<double>& rgb, double h) {
  const auto j = LinearToLabJacobian(rgb);
  double scale = 0.0, worst = 0.0;
  for (int c = 0; c < 3; ++c) {
    Vec3<double> hi = rgb, lo = rgb;
    hi[c] += h;
    lo[c] -= h;
    const Vec3<double> fh = LinearToLab(hi), fl = LinearToLab(lo);
    for (int r = 0; r < 3; ++r) {
      const double fd = (fh[r] - fl[r]) / (2 * h);
      scale = std::max(scale, std::abs(j[r][c]));
      worst = std::max(worst, std::abs(fd - j[r][c]));
    }
  }
  EXPECT_LT(worst / scale, 1e-6) << rgb[0] << " " << rgb[1] << " " << rgb[2];
}

TEST(ColorSpace, LinearToLabJacobianMatchesFiniteDifferences) {
  std::mt19937_64 rng(7);
  // Cube-root branch: every channel >= 0.05 keeps X/Xn, Y/Yn, Z/Zn >= 0.05 > (6/29)^3.
  std::uniform_real_distribution<double> bright(0.05, 1.0);
  for (int i = 0; i < 200; ++i) CheckJacobian({bright(rng), bright(rng), bright(rng)}, 1e-5);
  // Linear branch: channels <= 0.008 keep all three ratios below (6/29)^3 = 0.008856.
  std::uniform_real_distribution<double> dark(0.0, 0.008);
  for (int i = 0; i < 50; ++i) CheckJacobian({dark(rng), dark(rng), dark(rng)}, 1e-7);
  // The float instantiation agrees with the double one.
  const Vec3<double> p{0.3, 0.6, 0.2};
  const auto jd = LinearToLabJacobian(p);
  const auto jf = LinearToLabJacobian(Vec3<float>{0.3f, 0.6f, 0.2f});
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(jf[r][c], jd[r][c], 1e-4 * std::abs(jd[r][c]) + 1e-3);
}

}  // namespace
}  // namespace fusedep::color
