// Broadband Kubelka-Munk: the analytic Lab Jacobian and the bulk (blocked, vectorised) forms.
#include "color/kubelka_munk.h"

#include <fmt/format.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <vector>
#if __has_include(<experimental/simd>)
// GCC 12 reports a false -Wmaybe-uninitialized inside the AVX-512 intrinsics (GCC bug 105593).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <experimental/simd>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
#define FUSEDEP_KM_SIMD 1
#else
#define FUSEDEP_KM_SIMD 0
#endif

#include "util/error.h"

namespace fusedep {

namespace {

// The bulk forms work on blocks of kBlock mixtures, transposed to structure-of-arrays so that
// every loop runs over mixtures (lanes) and vectorises; the number of materials is a template
// parameter, so the loops over materials unroll. A block's arrays (at most 13 KiB in float,
// 26 KiB in double) stay in L1.
constexpr std::size_t kBlock = 256;
constexpr std::size_t kLaneRound = 16;  // lanes computed per block: len rounded up to this
// From this many mixtures on, blocks are spread over the OpenMP threads.
constexpr std::size_t kParallelRows = 65536;

enum class Output { kReflectance, kLab };

template <class T>
struct Coefficients {
  T k[3][kMaxMaterials];
  T s[3][kMaxMaterials];
  T xyz[3][3];  // linear sRGB -> XYZ / white: the CIELAB companding argument t per channel
};

// x[i] = sqrt(x[i]) for x[i] >= 0 and n a multiple of kLaneRound. Through std::experimental::simd
// where there is one: with errno semantics (the default, -fmath-errno) GCC will not vectorise a
// loop of std::sqrt, and the number of lanes computed per block is a multiple of any native
// width.
template <class T>
void SqrtLanes(T* x, std::size_t n) {
#if FUSEDEP_KM_SIMD
  using V = std::experimental::native_simd<T>;
  static_assert(kLaneRound % V::size() == 0);
  for (std::size_t i = 0; i < n; i += V::size()) {
    V v(x + i, std::experimental::element_aligned);
    std::experimental::sqrt(v).copy_to(x + i, std::experimental::element_aligned);
  }
#else
  for (std::size_t i = 0; i < n; ++i) x[i] = std::sqrt(x[i]);
#endif
}

// Cube root of a positive normal float, vectorisable: a bit-trick guess of t^(-1/3) (max
// relative error 3.4%), two Newton steps for the inverse cube root (no division; error ~2e-5),
// then one correction of the cube root itself. Max relative error 8e-8 on a dense sweep of the
// CIELAB range [0.0089, 1.3], about that of std::cbrt in float; kubelka_munk_bulk_test checks
// that bulk Lab stays as close to the double result as the scalar float template does.
inline float FastCbrt(float t) {
  constexpr std::uint32_t kMagic = 0x54a23300;  // minimises the guess's error over [1, 8)
  float y = std::bit_cast<float>(kMagic - std::bit_cast<std::uint32_t>(t) / 3u);
  const float t3 = t * (1.0f / 3.0f);
  y = y * (4.0f / 3.0f - t3 * (y * y * y));
  y = y * (4.0f / 3.0f - t3 * (y * y * y));
  const float c = t * y * y;
  return c + (t - c * c * c) * (y * y * (1.0f / 3.0f));
}

// CIELAB f(t) (color::LabF); float uses FastCbrt, double the library cube root.
inline float LabCompand(float t) {
  constexpr float d = static_cast<float>(color::kLabDelta);
  const float lin = t * (1.0f / (3.0f * d * d)) + 4.0f / 29.0f;
  const float cub = FastCbrt(t > d * d * d ? t : 1.0f);  // 1.0: a harmless argument
  return t > d * d * d ? cub : lin;
}
inline double LabCompand(double t) { return color::LabF(t); }

// One block: `len` (<= kBlock) mixtures of N materials at `w` (row-major) -> `out` (len x 3).
template <int N, class T>
void ForwardBlock(const Coefficients<T>& co, const T* w, T* out, std::size_t len, Output what) {
  alignas(64) T wt[N][kBlock];
  alignas(64) T r[3][kBlock];
  alignas(64) T ratio[kBlock], root[kBlock];
  const std::size_t lanes = (len + kLaneRound - 1) / kLaneRound * kLaneRound;
  for (std::size_t p = 0; p < len; ++p)
    for (int i = 0; i < N; ++i) wt[i][p] = w[p * N + i];
  for (std::size_t p = len; p < lanes; ++p)  // padding lanes: a copy of the first mixture
    for (int i = 0; i < N; ++i) wt[i][p] = w[i];
  const T floor = T(KubelkaMunk::kMinRatio);
  for (int c = 0; c < 3; ++c) {
    T kc[N], sc[N];
    for (int i = 0; i < N; ++i) {
      kc[i] = co.k[c][i];
      sc[i] = co.s[c][i];
    }
    // The scalar formula, term by term: a = max(k / s, floor), R = 1 / (1 + a + sqrt(a^2 + 2a)).
    for (std::size_t p = 0; p < lanes; ++p) {
      T k = 0, s = 0;
      for (int i = 0; i < N; ++i) {
        k += wt[i][p] * kc[i];
        s += wt[i][p] * sc[i];
      }
      const T q = k / s;
      const T a = q < floor ? floor : q;  // max(q, floor); a NaN q stays NaN, as in std::max
      ratio[p] = a;
      root[p] = a * a + T(2) * a;
    }
    SqrtLanes(root, lanes);
    for (std::size_t p = 0; p < lanes; ++p) r[c][p] = T(1) / (T(1) + ratio[p] + root[p]);
  }
  if (what == Output::kLab) {
    for (std::size_t p = 0; p < lanes; ++p) {
      T f[3];
      for (int row = 0; row < 3; ++row)
        f[row] = LabCompand(co.xyz[row][0] * r[0][p] + co.xyz[row][1] * r[1][p] +
                            co.xyz[row][2] * r[2][p]);
      r[0][p] = T(116) * f[1] - T(16);
      r[1][p] = T(500) * (f[0] - f[1]);
      r[2][p] = T(200) * (f[1] - f[2]);
    }
  }
  for (std::size_t p = 0; p < len; ++p)
    for (int c = 0; c < 3; ++c) out[p * 3 + c] = r[c][p];
}

template <int N, class T>
void ForwardRows(const Coefficients<T>& co, const T* w, T* out, std::size_t rows, Output what) {
  const std::int64_t blocks = static_cast<std::int64_t>((rows + kBlock - 1) / kBlock);
#pragma omp parallel for schedule(static) if (rows >= kParallelRows)
  for (std::int64_t b = 0; b < blocks; ++b) {
    const std::size_t base = static_cast<std::size_t>(b) * kBlock;
    ForwardBlock<N>(co, w + base * N, out + base * 3, std::min(kBlock, rows - base), what);
  }
}

template <class T>
void Forward(int n, const double (&k)[3][kMaxMaterials], const double (&s)[3][kMaxMaterials],
             std::span<const T> w, std::span<T> out, Output what) {
  const std::size_t m = static_cast<std::size_t>(n);
  if (w.size() % m != 0 || out.size() != w.size() / m * 3)
    throw Error("Kubelka-Munk: mixture and colour arrays disagree in length");
  Coefficients<T> co{};
  for (int c = 0; c < 3; ++c)
    for (int i = 0; i < n; ++i) {
      co.k[c][i] = T(k[c][i]);
      co.s[c][i] = T(s[c][i]);
    }
  for (int row = 0; row < 3; ++row)
    for (int c = 0; c < 3; ++c)
      co.xyz[row][c] = T(color::kLinearSrgbToXyz[row][c] / color::kD65White[row]);
  const std::size_t rows = w.size() / m;
  switch (n) {
    case 2:
      return ForwardRows<2>(co, w.data(), out.data(), rows, what);
    case 3:
      return ForwardRows<3>(co, w.data(), out.data(), rows, what);
    case 4:
      return ForwardRows<4>(co, w.data(), out.data(), rows, what);
    case 5:
      return ForwardRows<5>(co, w.data(), out.data(), rows, what);
    case 6:
      return ForwardRows<6>(co, w.data(), out.data(), rows, what);
    case 7:
      return ForwardRows<7>(co, w.data(), out.data(), rows, what);
    default:
      return ForwardRows<8>(co, w.data(), out.data(), rows, what);
  }
}

static_assert(kMaxMaterials == 8, "Forward dispatches on 2..8 materials");

}  // namespace

KubelkaMunk::KubelkaMunk(const Materials& materials) : n_(materials.size()) {
  if (n_ < 2 || n_ > kMaxMaterials)
    throw Error(fmt::format("Kubelka-Munk: needs 2 to {} materials, got {}", kMaxMaterials, n_));
  for (int i = 0; i < n_; ++i)
    for (int c = 0; c < 3; ++c) {
      k_[c][i] = materials.items[i].absorption[c];
      s_[c][i] = materials.items[i].scattering[c];
    }
}

color::Vec3<double> KubelkaMunk::LabJacobian(const double* w, double* jacobian) const {
  color::Vec3<double> rgb{};
  double dr_dw[3][kMaxMaterials];
  for (int c = 0; c < 3; ++c) {
    double k = 0, s = 0;
    for (int i = 0; i < n_; ++i) {
      k += w[i] * k_[c][i];
      s += w[i] * s_[c][i];
    }
    const double raw = k / s;
    const bool floored = raw < kMinRatio;
    const double a = floored ? kMinRatio : raw;
    const double root = std::sqrt(a * a + 2.0 * a);
    const double r = 1.0 / (1.0 + a + root);
    rgb[c] = r;
    // dR/da = -R^2 (1 + (a + 1) / sqrt(a^2 + 2a)); da/dw_i = (K_i - a S_i) / S.
    const double dr_da = floored ? 0.0 : -r * r * (1.0 + (a + 1.0) / root);
    for (int i = 0; i < n_; ++i) dr_dw[c][i] = dr_da * (k_[c][i] - a * s_[c][i]) / s;
  }
  const auto dlab = color::LinearToLabJacobian(rgb);  // 3 x 3
  for (int row = 0; row < 3; ++row)
    for (int i = 0; i < n_; ++i)
      jacobian[row * n_ + i] =
          dlab[row][0] * dr_dw[0][i] + dlab[row][1] * dr_dw[1][i] + dlab[row][2] * dr_dw[2][i];
  return color::LinearToLab(rgb);
}

template <class T>
void KubelkaMunk::ReflectanceBulk(std::span<const T> w, std::span<T> rgb) const {
  Forward<T>(n_, k_, s_, w, rgb, Output::kReflectance);
}

void KubelkaMunk::Reflectance(std::span<const float> w, std::span<float> rgb) const {
  ReflectanceBulk(w, rgb);
}
void KubelkaMunk::Reflectance(std::span<const double> w, std::span<double> rgb) const {
  ReflectanceBulk(w, rgb);
}

void KubelkaMunk::Lab(std::span<const float> w, std::span<float> lab) const {
  Forward<float>(n_, k_, s_, w, lab, Output::kLab);
}

void KubelkaMunk::Lab(std::span<const double> w, std::span<double> lab) const {
  Forward<double>(n_, k_, s_, w, lab, Output::kLab);
}

void KubelkaMunk::Srgb(std::span<const double> w, std::span<float> srgb) const {
  std::vector<double> lin(srgb.size());
  ReflectanceBulk(w, std::span<double>(lin));
  for (std::size_t i = 0; i < lin.size(); ++i)
    srgb[i] = static_cast<float>(color::LinearToSrgb(lin[i]));
}

}  // namespace fusedep
