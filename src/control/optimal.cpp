// The optimal controller: fused model kernels, the simplex solvers, chunks and receding horizon.
#include "control/optimal.h"

#include <fmt/format.h>
#include <omp.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <exception>
#include <iterator>
#include <limits>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <type_traits>
#include <utility>

#include "color/color_space.h"
#include "print/nozzle_kernel.h"
#include "util/error.h"
#include "util/json.h"

namespace fusedep {
namespace {

using Clock = std::chrono::steady_clock;
using nozzle_kernel::AdjointMix;
using nozzle_kernel::Mix;

// Pixels per structure-of-arrays block of the colour kernel (its arrays stay in L1).
constexpr int kBlock = 64;
constexpr int kShortBlock = 16;  // lanes for blocks of at most this many pixels
// Armijo sufficient-decrease constant and the backtracking limit.
constexpr double kArmijo = 1e-4;
constexpr int kMaxBacktracks = 40;
// Clamp of the Barzilai-Borwein step (mixture units per unit of gradient).
constexpr double kMinStep = 1e-14;
constexpr double kMaxStep = 1e6;
// An objective below this per pixel (DeltaE76 1e-5: the float rounding of the CIELAB targets)
// is treated as exact, and a solve stops there.
constexpr double kNegligiblePerPixel = 1e-10;

// The Kubelka-Munk constants (per channel and material) and the XYZ/white matrix of CIELAB.
struct Model {
  double k[3][kMaxMaterials] = {};
  double s[3][kMaxMaterials] = {};
  double xyz[3][3] = {};  // row j: (linear sRGB -> XYZ)_j / white_j
  double xi = 0;
  double keep = 0;  // 1 - xi, computed as NozzleForward does
};

Model MakeModel(const KubelkaMunk& km, const NozzleParams& nozzle) {
  Model m;
  for (int c = 0; c < 3; ++c)
    for (int i = 0; i < km.materials(); ++i) {
      m.k[c][i] = km.absorption(c, i);
      m.s[c][i] = km.scattering(c, i);
    }
  for (int j = 0; j < 3; ++j)
    for (int c = 0; c < 3; ++c) m.xyz[j][c] = color::kLinearSrgbToXyz[j][c] / color::kD65White[j];
  m.xi = nozzle.xi;
  m.keep = 1.0 - nozzle.xi;
  return m;
}

// 1 / sqrt(x) for a positive normal x, branch-free and vectorisable: a bit-trick guess
// (max relative error 3.5%, constant fitted over one period [1, 4)) and four Newton steps
// y <- y (3 - x y^2) / 2, each about squaring the error (max relative error 4.4e-16).
inline double InverseSqrt(double x) {
  constexpr std::uint64_t kMagic = 0x5fe6f00000000000ull;
  double y = std::bit_cast<double>(kMagic - (std::bit_cast<std::uint64_t>(x) >> 1));
  const double half = 0.5 * x;
  for (int k = 0; k < 4; ++k) y = y * (1.5 - half * (y * y));
  return y;
}

// CIELAB's f(t) and its derivative f'(t), branch-free. The cube root comes from t^(-1/3): a
// float bit-trick guess (max relative error 3.4%, constant fitted over [1, 8)), two Newton
// steps y <- y (4 - t y^3) / 3 in float and two in double; then
// cbrt(t) = t y^2 and f'(t) = y^2 / 3 (max relative errors 1.0e-15 and 1.7e-15 over [0.009, 1.3]).
inline void LabFAndSlope(double t, double& f, double& slope) {
  constexpr double d = color::kLabDelta;
  constexpr double lin = 1.0 / (3.0 * d * d);
  const bool cubic = t > d * d * d;
  const double tc = cubic ? t : 1.0;  // 1: a harmless argument for the unused branch
  constexpr std::uint32_t kMagic = 0x54a23300u;
  const float tf = static_cast<float>(tc);
  float yf = std::bit_cast<float>(kMagic - std::bit_cast<std::uint32_t>(tf) / 3u);
  const float tf3 = tf * (1.0f / 3.0f);
  for (int k = 0; k < 2; ++k) yf = yf * (4.0f / 3.0f - tf3 * (yf * yf * yf));
  double y = yf;
  const double t3 = tc * (1.0 / 3.0);
  for (int k = 0; k < 2; ++k) y = y * (4.0 / 3.0 - t3 * (y * y * y));
  const double y2 = y * y;
  f = cubic ? tc * y2 : t * lin + 4.0 / 29.0;
  slope = cubic ? y2 * (1.0 / 3.0) : lin;
}

// Copies `len` <= L pixels of mixtures m (len x N), targets y (len x 3) and weights q (len
// values; null: every weight 1) into lanes (one row per material or channel); padding lanes repeat
// the first pixel, so every block runs the same fixed-length loop.
template <int N, int L>
void LoadLanes(const double* __restrict m, const float* __restrict y, const float* __restrict q,
               int len, double (&w)[N][L], double (&yt)[3][L], double (&wt)[L]) {
  for (int p = 0; p < len; ++p) {
    for (int i = 0; i < N; ++i) w[i][p] = m[p * N + i];
    for (int c = 0; c < 3; ++c) yt[c][p] = static_cast<double>(y[p * 3 + c]);
    wt[p] = q ? static_cast<double>(q[p]) : 1.0;
  }
  for (int p = len; p < L; ++p) {
    for (int i = 0; i < N; ++i) w[i][p] = w[i][0];
    for (int c = 0; c < 3; ++c) yt[c][p] = yt[c][0];
    wt[p] = wt[0];
  }
}

// Lane p's Kubelka-Munk reflectance per channel c from the mixture w[.][p]: inv_s = 1 / S_c,
// the ratio a = K_c / S_c floored at KubelkaMunk::kMinRatio, R = 1 / (1 + a + sqrt(a^2 + 2a)),
// and dr = dR/da = -R / sqrt(a^2 + 2a) (times 1/S with kOverS), 0 where the ratio is floored.
// Inlined into the lane loops, which it must not keep from vectorising.
template <bool kOverS, int N, int L>
[[gnu::always_inline]] inline void LaneReflectance(const Model& mo, const double (&w)[N][L], int p,
                                                   double* r, double* a, double* dr,
                                                   double* inv_s) {
#pragma GCC unroll 8
  for (int c = 0; c < 3; ++c) {
    double k = 0.0, s = 0.0;
#pragma GCC unroll 8
    for (int i = 0; i < N; ++i) {
      k += w[i][p] * mo.k[c][i];
      s += w[i][p] * mo.s[c][i];
    }
    inv_s[c] = 1.0 / s;
    const double raw = k * inv_s[c];
    const bool floored = raw < KubelkaMunk::kMinRatio;
    a[c] = floored ? KubelkaMunk::kMinRatio : raw;
    const double x = a[c] * (a[c] + 2.0);
    const double inv_root = InverseSqrt(x);
    r[c] = 1.0 / (1.0 + a[c] + x * inv_root);
    if constexpr (kOverS)
      dr[c] = floored ? 0.0 : -r[c] * inv_root * inv_s[c];
    else
      dr[c] = floored ? 0.0 : -r[c] * inv_root;
  }
}

// Sum over `len` <= kBlock pixels of q_p |Lab(KM(m_p)) - y_p|^2 (m: len x N mixtures, y: len x 3
// CIELAB, q: len weights or null for all 1), and with kGradient its gradient with respect to m
// into gm (len x N). A weight of 1 multiplies exactly, so unweighted results are bit for bit
// those of the unweighted sum. Reverse mode:
// e = Lab - y, through CIELAB's f, the XYZ matrix, R(a) = 1 / (1 + a + sqrt(a^2 + 2a)) with
// dR/da = -R / sqrt(a^2 + 2a), and a = K / S with da/dw_i = (K_i - a S_i) / S.
template <int N, bool kGradient, int L>
double ColorLanes(const Model& mo, const double* __restrict m, const float* __restrict y,
                  const float* __restrict q, double* __restrict gm, int len) {
  alignas(64) double w[N][L];
  alignas(64) double g[N][L];
  alignas(64) double yt[3][L];
  alignas(64) double wt[L];
  LoadLanes<N, L>(m, y, q, len, w, yt, wt);
  double sum = 0.0;
#pragma omp simd reduction(+ : sum)
  for (int p = 0; p < L; ++p) {
    double r[3], a[3], dr[3], inv_s[3];
    LaneReflectance<false>(mo, w, p, r, a, dr, inv_s);
    double f[3], fs[3];
#pragma GCC unroll 8
    for (int j = 0; j < 3; ++j)
      LabFAndSlope(mo.xyz[j][0] * r[0] + mo.xyz[j][1] * r[1] + mo.xyz[j][2] * r[2], f[j], fs[j]);
    const double el = 116.0 * f[1] - 16.0 - yt[0][p];
    const double ea = 500.0 * (f[0] - f[1]) - yt[1][p];
    const double eb = 200.0 * (f[1] - f[2]) - yt[2][p];
    sum += p < len ? wt[p] * (el * el + ea * ea + eb * eb) : 0.0;
    if constexpr (kGradient) {
      // d(sum)/df_j, then d/dt_j = that times f'(t_j); the weight scales the residual's pull.
      const double ql = wt[p] * el, qa = wt[p] * ea, qb = wt[p] * eb;
      const double gt0 = 1000.0 * qa * fs[0];
      const double gt1 = (232.0 * ql - 1000.0 * qa + 400.0 * qb) * fs[1];
      const double gt2 = -400.0 * qb * fs[2];
      double ga[3], gas[3];
#pragma GCC unroll 8
      for (int c = 0; c < 3; ++c) {
        const double gr = mo.xyz[0][c] * gt0 + mo.xyz[1][c] * gt1 + mo.xyz[2][c] * gt2;
        ga[c] = gr * dr[c] * inv_s[c];
        gas[c] = ga[c] * a[c];
      }
#pragma GCC unroll 8
      for (int i = 0; i < N; ++i) {
        double acc = 0.0;
#pragma GCC unroll 8
        for (int c = 0; c < 3; ++c) acc += ga[c] * mo.k[c][i] - gas[c] * mo.s[c][i];
        g[i][p] = acc;
      }
    }
  }
  if constexpr (kGradient)
    for (int p = 0; p < len; ++p)
      for (int i = 0; i < N; ++i) gm[p * N + i] = g[i][p];
  return sum;
}

// ColorLanes over a block of `len` <= kBlock pixels, on 16 lanes when that is enough (short
// receding-horizon windows), else on kBlock.
template <int N, bool kGradient>
double ColorBlock(const Model& mo, const double* m, const float* y, const float* q, double* gm,
                  int len) {
  return len <= kShortBlock ? ColorLanes<N, kGradient, kShortBlock>(mo, m, y, q, gm, len)
                            : ColorLanes<N, kGradient, kBlock>(mo, m, y, q, gm, len);
}

// The weighted residuals e = sqrt(q_p) (Lab(KM(m_p)) - y_p) (res: len x 3) and their Jacobians
// sqrt(q_p) d(Lab)/dm (jac: len x 3 x N, row-major per pixel) of `len` <= kBlock pixels with
// weights qw (len values, or null for all 1); returns the sum of |e|^2. With the weights inside
// the residuals, the Gauss-Newton model below is that of the weighted objective. curv (len)
// receives each pixel's 2 trace(J^T J) of the unweighted Jacobian (the damping scale of a step,
// whatever its weight). The same arithmetic as ColorBlock, in forward mode.
template <int N, int L>
double JacobianLanes(const Model& mo, const double* __restrict m, const float* __restrict y,
                     const float* __restrict qw, double* __restrict res, double* __restrict jac,
                     double* __restrict curv, int len) {
  alignas(64) double w[N][L];
  alignas(64) double yt[3][L];
  alignas(64) double wt[L];
  alignas(64) double ct[L];
  alignas(64) double et[3][L];
  alignas(64) double jt[3][N][L];
  LoadLanes<N, L>(m, y, qw, len, w, yt, wt);
  double sum = 0.0;
#pragma omp simd reduction(+ : sum)
  for (int p = 0; p < L; ++p) {
    double r[3], a[3], dr[3], inv_s[3];
    LaneReflectance<true>(mo, w, p, r, a, dr, inv_s);  // dr: dR/da * 1/S
    double f[3], fs[3];
#pragma GCC unroll 8
    for (int j = 0; j < 3; ++j)
      LabFAndSlope(mo.xyz[j][0] * r[0] + mo.xyz[j][1] * r[1] + mo.xyz[j][2] * r[2], f[j], fs[j]);
    const double sq = std::sqrt(wt[p]);  // exactly 1 for a weight of 1
    const double el = sq * (116.0 * f[1] - 16.0 - yt[0][p]);
    const double ea = sq * (500.0 * (f[0] - f[1]) - yt[1][p]);
    const double eb = sq * (200.0 * (f[1] - f[2]) - yt[2][p]);
    et[0][p] = el;
    et[1][p] = ea;
    et[2][p] = eb;
    sum += p < len ? el * el + ea * ea + eb * eb : 0.0;
    // d(Lab)/dR_c, then times dR_c/dw_i = dr_c (K_ci - a_c S_ci).
    double dl[3], da[3], db[3];
#pragma GCC unroll 8
    for (int c = 0; c < 3; ++c) {
      const double x0 = fs[0] * mo.xyz[0][c], x1 = fs[1] * mo.xyz[1][c], x2 = fs[2] * mo.xyz[2][c];
      dl[c] = 116.0 * x1 * dr[c];
      da[c] = 500.0 * (x0 - x1) * dr[c];
      db[c] = 200.0 * (x1 - x2) * dr[c];
    }
    double curvature = 0.0;  // trace(J^T J) of the unweighted Jacobian
#pragma GCC unroll 8
    for (int i = 0; i < N; ++i) {
      double jl = 0.0, ja = 0.0, jb = 0.0;
#pragma GCC unroll 8
      for (int c = 0; c < 3; ++c) {
        const double q = mo.k[c][i] - a[c] * mo.s[c][i];
        jl += dl[c] * q;
        ja += da[c] * q;
        jb += db[c] * q;
      }
      jt[0][i][p] = jl * sq;
      jt[1][i][p] = ja * sq;
      jt[2][i][p] = jb * sq;
      curvature += jl * jl + ja * ja + jb * jb;
    }
    ct[p] = 2.0 * curvature;
  }
  for (int p = 0; p < len; ++p) {
    for (int c = 0; c < 3; ++c) res[p * 3 + c] = et[c][p];
    for (int c = 0; c < 3; ++c)
      for (int i = 0; i < N; ++i) jac[(p * 3 + c) * N + i] = jt[c][i][p];
    curv[p] = ct[p];
  }
  return sum;
}

template <int N>
double JacobianBlock(const Model& mo, const double* m, const float* y, const float* q, double* res,
                     double* jac, double* curv, int len) {
  return len <= kShortBlock ? JacobianLanes<N, kShortBlock>(mo, m, y, q, res, jac, curv, len)
                            : JacobianLanes<N, kBlock>(mo, m, y, q, res, jac, curv, len);
}

// Euclidean projection of x (N values) onto the simplex into out, branch-free: Michelot's
// algorithm, which repeatedly drops the entries at or below the current threshold
// tau = (sum of kept - 1) / count; N rounds always suffice.
template <int N>
inline void ProjectRow(const double* x, double* out) {
  bool keep[N];
  for (int i = 0; i < N; ++i) keep[i] = true;
  double tau = 0.0;
  for (int round = 0; round < N; ++round) {
    double sum = 0.0, count = 0.0;
    for (int i = 0; i < N; ++i) {
      sum += keep[i] ? x[i] : 0.0;
      count += keep[i] ? 1.0 : 0.0;
    }
    tau = (sum - 1.0) / count;
    for (int i = 0; i < N; ++i) keep[i] = keep[i] && x[i] > tau;
  }
  for (int i = 0; i < N; ++i) out[i] = std::max(x[i] - tau, 0.0);
}

// One zero-delay problem (see the header): `rows` commands v driving the chamber from
// `chamber` (the mixture deposited just before the first of them), targets rows x 3, weights
// rows values (null: every weight 1).
struct Window {
  std::int64_t rows = 0;
  const float* target = nullptr;
  const double* chamber = nullptr;
  const float* weight = nullptr;
  const float* WeightAt(std::int64_t row) const { return weight ? weight + row : nullptr; }
};

// J of the commands v over the window and, if gm is non-null, dJ/dM in gm (rows x N). The
// nozzle step and the colour kernel are fused per block; the mixtures live only in the block.
// Steps the nozzle over the commands v of the window block by block from its chamber, and
// returns the sum of block(b, len, m) over the blocks, m being the len x N mixtures of rows
// [b, b + len). The mixtures live only in the block.
template <int N, class Block>
double SumMixedBlocks(const Model& mo, const Window& win, const double* v, Block&& block) {
  alignas(64) double m[kBlock * N];
  double state[N];
  for (int i = 0; i < N; ++i) state[i] = win.chamber[i];
  double sum = 0.0;
  for (std::int64_t b = 0; b < win.rows; b += kBlock) {
    const int len = static_cast<int>(std::min<std::int64_t>(kBlock, win.rows - b));
    for (int p = 0; p < len; ++p) {
      const double* in = v + (b + p) * N;
      for (int i = 0; i < N; ++i) m[p * N + i] = state[i] = Mix(mo.keep, state[i], mo.xi, in[i]);
    }
    sum += block(b, len, static_cast<const double*>(m));
  }
  return sum;
}

template <int N>
double Evaluate(const Model& mo, const Window& win, const double* v, double* gm) {
  return SumMixedBlocks<N>(mo, win, v, [&](std::int64_t b, int len, const double* m) {
    return gm ? ColorBlock<N, true>(mo, m, win.target + b * 3, win.WeightAt(b), gm + b * N, len)
              : ColorBlock<N, false>(mo, m, win.target + b * 3, win.WeightAt(b), nullptr, len);
  });
}

// g = A^T gm for the zero-delay nozzle: lambda_j = gm_j + (1 - xi) lambda_{j+1}, g_j = xi lambda_j.
template <int N>
void Adjoint(const Model& mo, std::int64_t rows, const double* gm, double* g) {
  double lambda[N] = {};
  for (std::int64_t j = rows - 1; j >= 0; --j) {
    for (int i = 0; i < N; ++i) {
      lambda[i] = AdjointMix(mo.keep, lambda[i], gm[j * N + i]);
      g[j * N + i] = mo.xi * lambda[i];
    }
  }
}

struct SolveResult {
  double objective = 0;
  int iterations = 0;
};

// Optional trace of a solve: objective before iteration 1 and after each, with timestamps.
struct Trace {
  std::vector<double>* objective = nullptr;
  std::vector<double>* seconds = nullptr;
  Clock::time_point start;
  double offset = 0;  // added to each objective (the pixels no command reaches)
  void Record(double j) const {
    if (!objective) return;
    objective->push_back(j + offset);
    seconds->push_back(std::chrono::duration<double>(Clock::now() - start).count());
  }
};

// Spectral projected gradient on a product of simplices (Birgin, Martinez and Raydan, SIAM J.
// Optim. 10(4), 2000, with a monotone line search): d = P(v - alpha g) - v, Armijo backtracking
// along d, alpha from the Barzilai-Borwein quotient s.s / s.y. Owns its workspace, which grows
// to the largest window seen, so solving many windows allocates nothing after the first.
template <int N>
class SpgSolver {
 public:
  // Minimises J over v (rows x N, on the simplex, updated in place).
  SolveResult Solve(const Model& mo, const Window& win, double* v, int max_iterations,
                    double tolerance, const Trace& trace = {}) {
    const std::size_t size = static_cast<std::size_t>(win.rows) * N;
    Reserve(size);
    double* gm = gm_.data();
    double* g = g_.data();
    double* d = d_.data();
    double* vt = vt_.data();
    double* gt = gt_.data();
    SolveResult res;
    double j = Evaluate<N>(mo, win, v, gm);
    trace.Record(j);
    res.objective = j;
    if (max_iterations <= 0 || j <= kNegligiblePerPixel * static_cast<double>(win.rows)) return res;
    Adjoint<N>(mo, win.rows, gm, g);
    double alpha = alpha_;
    if (!(alpha > 0.0)) {
      // First step: at most 0.1 of mixture on any entry.
      double gmax = 0.0;
      for (std::size_t i = 0; i < size; ++i) gmax = std::max(gmax, std::abs(g[i]));
      alpha = gmax > 0.0 ? 0.1 / gmax : 1.0;
    }
    for (int it = 0; it < max_iterations; ++it) {
      // Projected direction and the directional derivative g.d.
      double gd = 0.0;
      for (std::int64_t r = 0; r < win.rows; ++r) {
        double x[N];
        const double* vr = v + r * N;
        const double* gr = g + r * N;
        double* dr = d + r * N;
        for (int i = 0; i < N; ++i) x[i] = vr[i] - alpha * gr[i];
        ProjectRow<N>(x, dr);
        for (int i = 0; i < N; ++i) {
          dr[i] -= vr[i];
          gd += gr[i] * dr[i];
        }
      }
      if (!(gd < 0.0)) break;  // stationary to rounding: no descent direction left
      // Backtracking along d: safeguarded quadratic interpolation of J(v + lambda d).
      double lambda = 1.0, jt = 0.0;
      bool accepted = false;
      for (int bt = 0; bt < kMaxBacktracks; ++bt) {
        for (std::size_t i = 0; i < size; ++i) vt[i] = v[i] + lambda * d[i];
        jt = Evaluate<N>(mo, win, vt, gm);
        if (jt <= j + kArmijo * lambda * gd) {
          accepted = true;
          break;
        }
        const double q = -gd * lambda * lambda / (2.0 * (jt - j - lambda * gd));
        lambda = std::clamp(q, 0.1 * lambda, 0.5 * lambda);
      }
      if (!accepted || !(jt < j)) break;  // no decrease representable: converged
      Adjoint<N>(mo, win.rows, gm, gt);
      // Barzilai-Borwein: s = lambda d, y = gt - g.
      double ss = 0.0, sy = 0.0;
      for (std::size_t i = 0; i < size; ++i) {
        const double s = lambda * d[i];
        ss += s * s;
        sy += s * (gt[i] - g[i]);
      }
      alpha = sy > 0.0 ? std::clamp(ss / sy, kMinStep, kMaxStep) : std::min(kMaxStep, 4 * alpha);
      const double decrease = j - jt;
      std::copy(vt, vt + size, v);
      std::swap(g_, gt_);
      g = g_.data();
      gt = gt_.data();
      j = jt;
      res.objective = j;
      res.iterations = it + 1;
      trace.Record(j);
      if (decrease < tolerance * (j + decrease) ||
          j <= kNegligiblePerPixel * static_cast<double>(win.rows))
        break;
    }
    alpha_ = alpha;
    return res;
  }

  // Forgets the step length carried from the last solve.
  void Reset() { alpha_ = 0.0; }
  void StartWindow() {}  // the step length carries over between windows

 private:
  void Reserve(std::size_t size) {
    if (gm_.size() >= size) return;
    for (auto* a : {&gm_, &g_, &d_, &vt_, &gt_}) a->resize(size);
  }

  std::vector<double> gm_, g_, d_, vt_, gt_;
  double alpha_ = 0.0;
};

// Projected Gauss-Newton with an exact Riccati solve. At the iterate v, each row's largest
// entry is its basic variable (it absorbs the row-sum constraint); an entry at zero whose
// reduced gradient g_i - g_basic is positive (raising it would raise J) is active and stays at
// zero. On the free entries the step minimises the damped Gauss-Newton model of J,
//
//     sum_j [ gM_j . dM_j + |J_j dM_j|^2 + nu_j / 2 |dv_j|^2 ],   dM = A dv,
//
// (J_j = d(Lab)/dM at pixel j, gM_j = 2 J_j^T e_j): a linear-quadratic control problem with
// state dM_j, control the free part of dv_j (row sum zero) and dynamics
// dM_j = (1 - xi) dM_{j-1} + xi dv_j, solved exactly by a backward Riccati recursion and a
// forward pass in O(rows N^3). Entries the step would drive below zero are then fixed at zero
// and the step is solved again (up to kActivePasses passes), and what is left is projected row
// by row onto the simplex. The trial point is accepted only if it lowers J and satisfies the
// Armijo condition; the Levenberg-Marquardt damping nu_j = mu xi^2 trace(2 J_j^T J_j) / N
// follows the ratio of actual to predicted decrease (down when the model is good, up when it is
// poor, and by 4x after a rejected trial).
template <int N>
class GaussNewtonSolver {
 public:
  SolveResult Solve(const Model& mo, const Window& win, double* v, int max_iterations,
                    double tolerance, const Trace& trace = {}) {
    const std::size_t rows = static_cast<std::size_t>(win.rows);
    Reserve(rows);
    SolveResult res;
    double j = EvaluateJacobian(mo, win, v, cur_);
    trace.Record(j);
    res.objective = j;
    if (max_iterations <= 0 || j <= kNegligiblePerPixel * static_cast<double>(rows)) return res;
    Adjoint<N>(mo, win.rows, cur_.gm.data(), g_.data());
    double mu = mu_;
    int rejections = 0;
    for (int it = 0; it < max_iterations;) {
      // Entries the step would drive below zero join the active set (moved exactly to zero),
      // and the step is solved again: a few passes leave little for the projection to cut.
      std::fill(fixed_.begin(), fixed_.begin() + rows, 0);
      for (int pass = 0; pass < kActivePasses; ++pass) {
        Backward(mo, win, v, mu);
        Forward(mo, win);
        if (pass + 1 == kActivePasses) break;
        bool grew = false;
        for (std::size_t r = 0; r < rows; ++r) {
          for (int i = 0; i < N; ++i) {
            if (v[r * N + i] + dv_[r * N + i] < 0.0 && !(fixed_[r] & (1u << i)) && i != basic_[r]) {
              fixed_[r] |= static_cast<std::uint8_t>(1u << i);
              grew = true;
            }
          }
        }
        if (!grew) break;
      }
      // The trial point: the step projected row by row onto the simplex.
      double gdelta = 0.0;
      for (std::size_t r = 0; r < rows; ++r) {
        double x[N];
        for (int i = 0; i < N; ++i) x[i] = v[r * N + i] + dv_[r * N + i];
        ProjectRow<N>(x, vt_.data() + r * N);
        for (int i = 0; i < N; ++i) {
          dv_[r * N + i] = vt_[r * N + i] - v[r * N + i];
          gdelta += g_[r * N + i] * dv_[r * N + i];
        }
      }
      const double jt = EvaluateJacobian(mo, win, vt_.data(), trial_);
      const double predicted = -ModelChange(mo, win);
      const double actual = j - jt;
      if (!(jt < j && jt <= j + kArmijo * std::min(gdelta, 0.0))) {
        // Rejected: trust the model less.
        mu *= 4.0;
        if (++rejections > kMaxRejections || mu > kMaxDamping) break;
        continue;
      }
      rejections = 0;
      const double rho = predicted > 0.0 ? actual / predicted : 0.0;
      if (rho > 0.75) mu = std::max(mu / 3.0, kMinDamping);
      if (rho < 0.25) mu = std::min(mu * 2.0, kMaxDamping);
      std::copy(vt_.begin(), vt_.begin() + rows * N, v);
      std::swap(cur_, trial_);
      Adjoint<N>(mo, win.rows, cur_.gm.data(), g_.data());
      j = jt;
      ++it;
      res.objective = j;
      res.iterations = it;
      trace.Record(j);
      if (actual < tolerance * (j + actual) || j <= kNegligiblePerPixel * static_cast<double>(rows))
        break;
    }
    mu_ = mu;
    return res;
  }

  // Before a full solve, and before each receding-horizon window: the initial damping. A
  // window starts less damped, as most of it is the previous window's solution (docs/optimal.md
  // has the measurements behind both values).
  void Reset() { mu_ = kInitialDamping; }
  void StartWindow() { mu_ = kWindowDamping; }

 private:
  static constexpr double kInitialDamping = 1e-3;
  static constexpr double kWindowDamping = 3e-4;
  static constexpr double kMinDamping = 1e-9;
  static constexpr double kMaxDamping = 1e6;
  static constexpr double kActiveBound = 1e-12;
  static constexpr int kMaxRejections = 8;
  static constexpr int kActivePasses = 4;

  // The model's state at one iterate.
  struct Point {
    std::vector<double> res, jac, gm;
    std::vector<double> curvature;  // per row: 2 trace(J^T J), unweighted
  };

  void Reserve(std::size_t rows) {
    if (g_.size() >= rows * N) return;
    for (Point* p : {&cur_, &trial_}) {
      p->res.resize(rows * 3);
      p->jac.resize(rows * 3 * N);
      p->gm.resize(rows * N);
      p->curvature.resize(rows);
    }
    for (auto* a : {&g_, &dv_, &vt_, &u0_, &h_}) a->resize(rows * N);
    f_.resize(rows * N * N);
    fixed_.resize(rows);
    basic_.resize(rows);
  }

  // J at v, with the residuals, Jacobians and dJ/dM stored in p.
  double EvaluateJacobian(const Model& mo, const Window& win, const double* v, Point& p) {
    const double sum = SumMixedBlocks<N>(mo, win, v, [&](std::int64_t b, int len, const double* m) {
      return JacobianBlock<N>(mo, m, win.target + b * 3, win.WeightAt(b), p.res.data() + b * 3,
                              p.jac.data() + b * 3 * N, p.curvature.data() + b, len);
    });
    // dJ/dM_j = 2 J_j^T e_j.
    for (std::int64_t r = 0; r < win.rows; ++r) {
      const double* e = p.res.data() + r * 3;
      const double* jr = p.jac.data() + r * 3 * N;
      for (int i = 0; i < N; ++i)
        p.gm[r * N + i] = 2.0 * (jr[i] * e[0] + jr[N + i] * e[1] + jr[2 * N + i] * e[2]);
    }
    return sum;
  }

  // Calls f(std::integral_constant<int, M>) for the number of free non-basic entries M.
  template <class Fn>
  static void RowDispatch(int m, Fn&& f) {
    [&]<int... M>(std::integer_sequence<int, M...>) {
      ((m == M ? (f(std::integral_constant<int, M>{}), 0) : 0), ...);
    }
    (std::make_integer_sequence<int, N>{});
  }

  // One row of the Riccati recursion with M free non-basic entries idx[0..M) and basic entry b.
  // With a = (1 - xi) dM_{j-1} + xi u0, dM_j = a + xi Z y and dv_j = u0 + Z y (Z's columns
  // e_idx - e_b), it minimises 1/2 dM_j^T S dM_j + s^T dM_j + nu/2 |dv_j|^2 over y:
  //     Q y = -(B a + c),  Q = xi^2 Z^T S Z + nu Z^T Z,  B = xi Z^T S,  c = xi Z^T s + nu Z^T u0,
  // and writes the law Z y = F a + h, and the value function of a into St and st (which hold S
  // and s on entry): St = S - B^T Q^-1 B, st = s - B^T Q^-1 c.
  // With Q = L L^T and W = L^-1 [B | c]: St = S - W^T W, st = s - W^T w_c, [F | h] = -Z L^-T W.
  template <int M>
  static void RowStep(const double (&S)[N][N], const double (&s)[N], const double* u0,
                      const int* idx, int b, double xi, double nu, double* F, double* h,
                      double (&St)[N][N], double (&st)[N]) {
    for (int i = 0; i < N * N; ++i) F[i] = 0.0;
    for (int i = 0; i < N; ++i) h[i] = 0.0;
    if constexpr (M > 0) {
      double W[M][N + 1], L[M][M];
      for (int e = 0; e < M; ++e) {
        const int ie = idx[e];
        for (int k = 0; k < N; ++k) W[e][k] = xi * (S[ie][k] - S[b][k]);
        W[e][N] = xi * (s[ie] - s[b]) + nu * (u0[ie] - u0[b]);
        for (int f = 0; f <= e; ++f) {
          const int jf = idx[f];
          const double zsz = S[ie][jf] - S[ie][b] - S[b][jf] + S[b][b];
          L[e][f] = xi * xi * zsz + nu * (e == f ? 2.0 : 1.0);
        }
      }
      // Cholesky in place (lower triangle), then W = L^-1 W by forward substitution.
      for (int e = 0; e < M; ++e) {
        for (int f = 0; f <= e; ++f) {
          double acc = L[e][f];
          for (int g = 0; g < f; ++g) acc -= L[e][g] * L[f][g];
          L[e][f] = f == e ? std::sqrt(std::max(acc, 1e-300)) : acc / L[f][f];
        }
        const double inv = 1.0 / L[e][e];
        for (int k = 0; k <= N; ++k) {
          double acc = W[e][k];
          for (int g = 0; g < e; ++g) acc -= L[e][g] * W[g][k];
          W[e][k] = acc * inv;
        }
      }
      for (int i = 0; i < N; ++i) {
        double acc = 0.0;
        for (int e = 0; e < M; ++e) acc += W[e][i] * W[e][N];
        st[i] -= acc;
        for (int k = i; k < N; ++k) {
          double wk = 0.0;
          for (int e = 0; e < M; ++e) wk += W[e][i] * W[e][k];
          St[i][k] -= wk;
          if (k != i) St[k][i] = St[i][k];
        }
      }
      // X = L^-T W by back substitution, in place; then [F | h] = -Z X.
      for (int e = M - 1; e >= 0; --e) {
        const double inv = 1.0 / L[e][e];
        for (int k = 0; k <= N; ++k) {
          double acc = W[e][k];
          for (int g = e + 1; g < M; ++g) acc -= L[g][e] * W[g][k];
          W[e][k] = acc * inv;
        }
      }
      for (int e = 0; e < M; ++e) {
        const int ie = idx[e];
        for (int k = 0; k < N; ++k) {
          F[ie * N + k] -= W[e][k];
          F[b * N + k] += W[e][k];
        }
        h[ie] -= W[e][N];
        h[b] += W[e][N];
      }
    }
  }

  // Riccati recursion from the last row back: fills u0_ (the active entries' moves), f_ and h_
  // (the closed-loop law dv_j = u0_j + F_j a + h_j for a = (1 - xi) dM_{j-1} + xi u0_j).
  void Backward(const Model& mo, const Window& win, const double* v, double mu) {
    double P[N][N] = {}, p[N] = {};
    for (std::int64_t r = win.rows - 1; r >= 0; --r) {
      const double* vr = v + r * N;
      const double* gr = g_.data() + r * N;
      const double* jr = cur_.jac.data() + r * 3 * N;
      double* u0 = u0_.data() + r * N;
      // Basic variable, active and free sets.
      int b = 0;
      for (int i = 1; i < N; ++i)
        if (vr[i] > vr[b]) b = i;
      basic_[r] = static_cast<std::int8_t>(b);
      const unsigned fixed = fixed_[r];
      int idx[N];
      int m = 0;
      u0[b] = 0.0;
      for (int i = 0; i < N; ++i) {
        if (i == b) continue;
        if ((fixed & (1u << i)) || (vr[i] <= kActiveBound && gr[i] > gr[b])) {
          u0[i] = -vr[i];
          u0[b] += vr[i];
        } else {
          u0[i] = 0.0;
          idx[m++] = i;
        }
      }
      // S = 2 J^T J + P, s = gM + p (the cost-to-go of dM_j); nu = the damping of dv_j.
      double S[N][N], s[N];
      double trace = 0.0;
      for (int i = 0; i < N; ++i)
        for (int k = i; k < N; ++k) {
          const double d =
              2.0 * (jr[i] * jr[k] + jr[N + i] * jr[N + k] + jr[2 * N + i] * jr[2 * N + k]);
          S[i][k] = S[k][i] = d;
          if (i == k) trace += d;
        }
      const double xi = mo.xi;
      // A weighted row is damped by its unweighted curvature, so that a row of weight 0 (whose
      // weighted Jacobian vanishes) is damped like any other; unweighted, the two are equal.
      if (win.weight) trace = cur_.curvature[r];
      const double nu = mu * xi * xi * trace / N + 1e-12;
      for (int i = 0; i < N; ++i) {
        for (int k = 0; k < N; ++k) S[i][k] += P[i][k];
        s[i] = cur_.gm[r * N + i] + p[i];
      }
      double* F = f_.data() + r * N * N;
      double* h = h_.data() + r * N;
      double St[N][N], st[N];
      for (int i = 0; i < N; ++i) {
        st[i] = s[i];
        for (int k = 0; k < N; ++k) St[i][k] = S[i][k];
      }
      RowDispatch(m, [&](auto mm) {
        RowStep<decltype(mm)::value>(S, s, u0, idx, b, xi, nu, F, h, St, st);
      });
      // Value function of dM_{j-1} = x through a = q x + xi u0: P = q^2 St, p = q (St xi u0 + st).
      const double q = mo.keep;
      for (int i = 0; i < N; ++i) {
        double acc = st[i];
        for (int k = 0; k < N; ++k) acc += St[i][k] * xi * u0[k];
        p[i] = q * acc;
        for (int k = 0; k < N; ++k) P[i][k] = q * q * St[i][k];
      }
    }
  }

  // The Gauss-Newton model's change of J for the step dv_ (undamped): with dM = A dv,
  // sum_j gM_j . dM_j + |J_j dM_j|^2.
  double ModelChange(const Model& mo, const Window& win) const {
    double x[N] = {};
    double sum = 0.0;
    for (std::int64_t r = 0; r < win.rows; ++r) {
      const double* jr = cur_.jac.data() + r * 3 * N;
      double lin = 0.0, jx[3] = {};
      for (int i = 0; i < N; ++i) {
        x[i] = Mix(mo.keep, x[i], mo.xi, dv_[r * N + i]);
        lin += cur_.gm[r * N + i] * x[i];
        for (int c = 0; c < 3; ++c) jx[c] += jr[c * N + i] * x[i];
      }
      sum += lin + jx[0] * jx[0] + jx[1] * jx[1] + jx[2] * jx[2];
    }
    return sum;
  }

  // The step dv from the closed-loop law, forward from dM_{-1} = 0.
  void Forward(const Model& mo, const Window& win) {
    double x[N] = {};
    for (std::int64_t r = 0; r < win.rows; ++r) {
      const double* u0 = u0_.data() + r * N;
      const double* F = f_.data() + r * N * N;
      const double* h = h_.data() + r * N;
      double a[N];
      for (int i = 0; i < N; ++i) a[i] = Mix(mo.keep, x[i], mo.xi, u0[i]);
      for (int i = 0; i < N; ++i) {
        double zy = h[i];
        for (int k = 0; k < N; ++k) zy += F[i * N + k] * a[k];
        x[i] = a[i] + mo.xi * zy;
        dv_[r * N + i] = u0[i] + zy;
      }
    }
  }

  Point cur_, trial_;
  std::vector<double> g_, dv_, vt_, u0_, h_, f_;
  std::vector<std::uint8_t> fixed_;  // per row: entries forced to zero by an earlier pass
  std::vector<std::int8_t> basic_;   // per row: the basic (largest) entry
  double mu_ = kInitialDamping;
};

// Calls f(std::integral_constant<int, K>) with K = materials, 2 to kMaxMaterials.
// (The chamber steps in this file, forward, linearised and adjoint, are nozzle_kernel's Mix and
// AdjointMix. Which product of a step GCC fuses into an FMA can depend on the loop around it;
// bench/compare-outputs.sh checks that the optimum's bits are those of the previous release.)
template <class F>
decltype(auto) DispatchMaterials(int materials, F&& f) {
  using Result = decltype(f(std::integral_constant<int, 2>{}));
  return nozzle_kernel::DispatchMaterials<2>(materials, f, [materials]() -> Result {
    throw Error(fmt::format("optimal controller: {} materials is not supported (2 to {})",
                            materials, kMaxMaterials));
  });
}

// The path-level problem in its zero-delay form.
struct PathProblem {
  int n = 0;                      // materials
  int delay = 0;                  // nozzle delay
  std::int64_t steps = 0;         // T
  std::int64_t rows = 0;          // commands that reach a pixel: max(0, T - delay)
  const float* target = nullptr;  // rows x 3: target_{j + delay} (borrowed)
  const float* weight = nullptr;  // rows: weight_{j + delay} (borrowed); null: every weight 1
  std::vector<double> chamber0;   // m_default
  double fixed_objective = 0;     // J of the first min(T, delay) pixels (default mixture)
};

template <int N>
PathProblem MakePathProblem(const Model& mo, const NozzleParams& nozzle,
                            std::span<const float> target_lab, std::span<const float> weight) {
  PathProblem pp;
  pp.n = N;
  pp.delay = nozzle.delay;
  pp.steps = static_cast<std::int64_t>(target_lab.size() / 3);
  pp.rows = std::max<std::int64_t>(0, pp.steps - nozzle.delay);
  pp.chamber0 = ResolvedDefaultMixture(nozzle, N);
  const std::size_t shift = static_cast<std::size_t>(std::min<std::int64_t>(pp.steps, pp.delay));
  pp.target = target_lab.data() + shift * 3;
  const float* q = weight.empty() ? nullptr : weight.data();
  if (q) pp.weight = q + shift;
  // The first `delay` pixels deposit m_default whatever the commands.
  double fixed[N];
  for (int i = 0; i < N; ++i) fixed[i] = pp.chamber0[static_cast<std::size_t>(i)];
  for (std::size_t t = 0; t < shift; ++t)
    pp.fixed_objective +=
        ColorBlock<N, false>(mo, fixed, target_lab.data() + t * 3, q ? q + t : nullptr, nullptr, 1);
  return pp;
}

// J over rows [begin, end) of the path (zero-delay form) for commands v (path rows x N),
// starting from the chamber `state` before row begin, which is advanced to row end - 1.
// Streams through a block buffer: no allocation proportional to the path.
template <int N>
double StreamObjective(const Model& mo, const PathProblem& pp, const double* v, std::int64_t begin,
                       std::int64_t end, double* state) {
  alignas(64) double m[kBlock * N];
  double sum = 0.0;
  for (std::int64_t b = begin; b < end; b += kBlock) {
    const int len = static_cast<int>(std::min<std::int64_t>(kBlock, end - b));
    for (int p = 0; p < len; ++p) {
      const double* in = v + (b + p) * N;
      double* out = m + p * N;
      for (int i = 0; i < N; ++i) out[i] = Mix(mo.keep, state[i], mo.xi, in[i]);
      for (int i = 0; i < N; ++i) state[i] = out[i];
    }
    sum += ColorBlock<N, false>(mo, m, pp.target + b * 3, pp.weight ? pp.weight + b : nullptr,
                                nullptr, len);
  }
  return sum;
}

void CheckInputs(const KubelkaMunk& km, const NozzleParams& nozzle,
                 std::span<const float> target_lab, std::span<const float> weight,
                 const Mixtures& u) {
  Validate(nozzle, km.materials());
  if (target_lab.size() % 3 != 0)
    throw Error(fmt::format("optimal controller: {} target values is not a multiple of 3 (Lab)",
                            target_lab.size()));
  if (u.materials != km.materials())
    throw Error(fmt::format("optimal controller: commands have {} materials, the model has {}",
                            u.materials, km.materials()));
  if (u.rows() != target_lab.size() / 3)
    throw Error(fmt::format("optimal controller: {} commands for {} target pixels", u.rows(),
                            target_lab.size() / 3));
  if (!weight.empty() && weight.size() != target_lab.size() / 3)
    throw Error(fmt::format("optimal controller: {} weights for {} target pixels", weight.size(),
                            target_lab.size() / 3));
  for (std::size_t t = 0; t < weight.size(); ++t)
    if (!std::isfinite(weight[t]) || weight[t] < 0.0f)
      throw Error(fmt::format("optimal controller: step {} has weight {}, not a finite value >= 0",
                              t, weight[t]));
}

void CheckOptions(const OptimalOptions& o, const NozzleParams& nozzle) {
  Validate(o);
  if (o.horizon > 0 && o.horizon <= nozzle.delay)
    throw Error(fmt::format(
        "optimal: horizon {} must exceed the nozzle delay {} (the first {} pixels ahead are "
        "already fixed by commands in flight)",
        o.horizon, nozzle.delay, nozzle.delay));
}

// Advances the chamber `state` over commands v[from, to) (zero-delay form).
template <int N>
void AdvanceChamber(const Model& mo, const double* v, std::int64_t from, std::int64_t to,
                    double* state) {
  for (std::int64_t j = from; j < to; ++j)
    for (int i = 0; i < N; ++i) state[i] = Mix(mo.keep, state[i], mo.xi, v[j * N + i]);
}

// Receding horizon over rows [start, end) from `state` (the chamber before row start),
// committing one command a step; rows [begin, end) are written to `out`, and the chamber
// before row begin is left in `at_begin`.
template <int N, class Solver>
void RecedingChunk(const Model& mo, const PathProblem& pp, const double* warm, int window,
                   int iterations, std::int64_t start, std::int64_t begin, std::int64_t end,
                   double* state, double* out, double* at_begin, Solver& solver,
                   std::vector<double>& v) {
  v.resize(static_cast<std::size_t>(window) * N);
  std::int64_t have = 0;  // leading rows of v that hold the previous window's solution
  solver.Reset();
  for (std::int64_t j = start; j < end; ++j) {
    if (j == begin) std::copy(state, state + N, at_begin);
    const std::int64_t len = std::min<std::int64_t>(window, pp.rows - j);
    for (std::int64_t r = have; r < len; ++r)
      for (int i = 0; i < N; ++i) v[r * N + i] = warm[(j + r) * N + i];
    const Window win{len, pp.target + j * 3, state, pp.weight ? pp.weight + j : nullptr};
    solver.StartWindow();
    solver.Solve(mo, win, v.data(), iterations, 0.0);
    if (j >= begin) std::copy(v.begin(), v.begin() + N, out + j * N);
    for (int i = 0; i < N; ++i) state[i] = Mix(mo.keep, state[i], mo.xi, v[i]);
    std::copy(v.begin() + N, v.begin() + len * N, v.begin());  // shift for the next window
    have = len - 1;
  }
}

template <int N, class Solver>
Mixtures Optimize(const KubelkaMunk& km, const NozzleParams& nozzle,
                  std::span<const float> target_lab, std::span<const float> weight,
                  const Mixtures& warm_start, const OptimalOptions& options, OptimalStats* stats,
                  const OptimalProgressFn& progress) {
  const Clock::time_point start_time = Clock::now();
  const Model mo = MakeModel(km, nozzle);
  const PathProblem pp = MakePathProblem<N>(mo, nozzle, target_lab, weight);
  Mixtures result = warm_start;
  const double* warm = warm_start.w.data();
  double* out = result.w.data();
  const std::int64_t rows = pp.rows;
  const bool split = options.chunk_steps > 0;
  const std::int64_t chunk = split ? options.chunk_steps : std::max<std::int64_t>(rows, 1);
  const std::int64_t chunks = (rows + chunk - 1) / chunk;
  const std::int64_t lead = split ? ChunkOverlap(nozzle.xi, options.overlap_tolerance) : 0;
  const bool receding = options.horizon > 0;
  // Commands per receding-horizon window: the pixels seen beyond those already in flight.
  const int window = receding ? options.horizon - nozzle.delay : 0;

  // Sequential pre-pass over the warm start: the chamber at each chunk's first row and the
  // objective of each chunk's rows (for the progress estimate).
  std::vector<double> chamber(static_cast<std::size_t>(chunks) * N);
  std::vector<double> own_warm(static_cast<std::size_t>(chunks));
  double initial = pp.fixed_objective;
  {
    double state[N];
    std::copy(pp.chamber0.begin(), pp.chamber0.end(), state);
    for (std::int64_t c = 0; c < chunks; ++c) {
      std::copy(state, state + N, chamber.begin() + c * N);
      own_warm[c] =
          StreamObjective<N>(mo, pp, warm, c * chunk, std::min(rows, (c + 1) * chunk), state);
      initial += own_warm[c];
    }
  }
  std::vector<double> own_result(static_cast<std::size_t>(chunks));
  std::vector<char> done(static_cast<std::size_t>(chunks), 0);
  std::vector<int> chunk_iterations(static_cast<std::size_t>(chunks), 0);
  std::mutex progress_mutex;
  std::int64_t rows_done = 0;
  if (stats) *stats = OptimalStats{};
  const bool trace = stats && chunks == 1 && !receding;

  const int threads = options.threads > 0 ? options.threads : omp_get_max_threads();
  const int team = static_cast<int>(std::clamp<std::int64_t>(chunks, 1, threads));
  std::exception_ptr failure;
#pragma omp parallel num_threads(team)
  {
    Solver solver;
    std::vector<double> v;
#pragma omp for schedule(dynamic, 1)
    for (std::int64_t c = 0; c < chunks; ++c) {
      try {
        const std::int64_t begin = c * chunk;
        const std::int64_t end = std::min(rows, begin + chunk);
        const std::int64_t wstart = std::max<std::int64_t>(0, begin - lead);
        // The chamber before row wstart, from the warm start.
        double state[N], at_begin[N];
        const std::int64_t from = wstart / chunk;
        std::copy(chamber.begin() + from * N, chamber.begin() + (from + 1) * N, state);
        AdvanceChamber<N>(mo, warm, from * chunk, wstart, state);
        if (receding) {
          RecedingChunk<N, Solver>(mo, pp, warm, window, options.horizon_iterations, wstart, begin,
                                   end, state, out, at_begin, solver, v);
        } else {
          const std::int64_t wend = std::min(rows, end + lead);
          v.assign(warm + wstart * N, warm + wend * N);
          const Window win{wend - wstart, pp.target + wstart * 3, state,
                           pp.weight ? pp.weight + wstart : nullptr};
          Trace tr;
          if (trace) tr = Trace{&stats->history, &stats->seconds, start_time, pp.fixed_objective};
          solver.Reset();
          chunk_iterations[c] =
              solver.Solve(mo, win, v.data(), options.iterations, options.tolerance, tr).iterations;
          std::copy(v.begin() + (begin - wstart) * N, v.begin() + (end - wstart) * N,
                    out + begin * N);
          std::copy(state, state + N, at_begin);
          AdvanceChamber<N>(mo, v.data(), 0, begin - wstart, at_begin);
        }
        if (progress) {
          const double own = StreamObjective<N>(mo, pp, out, begin, end, at_begin);
          std::lock_guard<std::mutex> lock(progress_mutex);
          own_result[c] = own;
          done[c] = 1;
          rows_done += end - begin;
          double estimate = pp.fixed_objective;
          for (std::int64_t k = 0; k < chunks; ++k)
            estimate += done[k] ? own_result[k] : own_warm[k];
          progress(static_cast<double>(rows_done) / static_cast<double>(rows), estimate);
        }
      } catch (...) {
#pragma omp critical(fusedep_optimal_failure)
        if (!failure) failure = std::current_exception();
      }
    }
  }
  if (failure) std::rethrow_exception(failure);

  if (stats) {
    stats->initial_objective = initial;
    double state[N];
    std::copy(pp.chamber0.begin(), pp.chamber0.end(), state);
    stats->objective = pp.fixed_objective + StreamObjective<N>(mo, pp, out, 0, rows, state);
    for (int it : chunk_iterations) stats->iterations = std::max(stats->iterations, it);
    stats->chunks = chunks;
    stats->overlap = static_cast<int>(lead);
  }
  return result;
}

struct SolverName {
  OptimalSolver solver;
  const char* name;
};
constexpr SolverName kSolverNames[] = {{OptimalSolver::kGaussNewton, "gauss-newton"},
                                       {OptimalSolver::kSpg, "spg"}};

const char* NameOf(OptimalSolver solver) {
  for (const SolverName& s : kSolverNames)
    if (s.solver == solver) return s.name;
  return "?";
}

// The weights as the solver takes them: empty when every one is 1 (the unweighted objective).
std::span<const float> UnlessUniform(const std::vector<float>& weight) {
  for (const float q : weight)
    if (q != 1.0f) return weight;
  return {};
}

class OptimalController : public Controller {
 public:
  explicit OptimalController(const ControllerOptions& options)
      : options_(options), optimal_(options.optimal) {
    if (optimal_.threads == 0) optimal_.threads = options.threads;
  }
  std::string name() const override { return "optimal"; }

 protected:
  Mixtures DoPlan(const Job& job, const ControllerProgressFn& progress) override {
    const Mixtures warm = MakeDelayController(options_)->Plan(job);
    OptimalProgressFn report;
    if (progress)
      report = [&progress](double fraction, double objective) {
        progress(fraction, fmt::format("J {:.4g}", objective));
      };
    Mixtures u = OptimizeCommands(*job.km, job.nozzle, job.target_lab, UnlessUniform(job.weight),
                                  warm, optimal_, nullptr, report);
    if (progress) progress(1.0, "");
    return u;
  }
  // metrics.json records the options the optimum was computed with, as given.
  void Describe(nlohmann::json& metrics) const override {
    metrics["optimal"] = ToJson(options_.optimal);
  }

 private:
  ControllerOptions options_;
  OptimalOptions optimal_;
};

}  // namespace

void Validate(const OptimalOptions& o) {
  if (o.iterations < 0)
    throw Error(fmt::format("optimal: iterations must be >= 0, got {}", o.iterations));
  if (!(o.tolerance >= 0.0))
    throw Error(fmt::format("optimal: tolerance must be >= 0, got {}", o.tolerance));
  if (o.horizon < 0)
    throw Error(fmt::format("optimal: horizon must be >= 0 pixels, got {}", o.horizon));
  if (o.horizon_iterations < 1)
    throw Error(
        fmt::format("optimal: horizon_iterations must be >= 1, got {}", o.horizon_iterations));
  if (o.chunk_steps < 0)
    throw Error(fmt::format("optimal: chunk_steps must be >= 0, got {}", o.chunk_steps));
  if (o.threads < 0) throw Error(fmt::format("optimal: threads must be >= 0, got {}", o.threads));
  if (!(o.overlap_tolerance > 0.0 && o.overlap_tolerance < 1.0))
    throw Error(
        fmt::format("optimal: overlap_tolerance must be in (0, 1), got {}", o.overlap_tolerance));
}

OptimalOptions OptimalOptionsFromJson(const nlohmann::json& json) {
  if (!json.is_object())
    throw Error(fmt::format("optimal options: expected a JSON object, got {}", json.type_name()));
  static const char* const kKeys[] = {
      "solver",      "iterations",        "tolerance", "horizon", "horizon_iterations",
      "chunk_steps", "overlap_tolerance", "threads"};
  for (const auto& item : json.items())
    if (std::find_if(std::begin(kKeys), std::end(kKeys),
                     [&](const char* k) { return item.key() == k; }) == std::end(kKeys))
      throw Error(fmt::format("optimal options: unknown key '{}'", item.key()));
  const JsonField f(json, "optimal options");
  OptimalOptions o;
  if (f["solver"].present()) {
    const std::string name = f["solver"].String();
    bool found = false;
    for (const SolverName& s : kSolverNames)
      if (name == s.name) {
        o.solver = s.solver;
        found = true;
      }
    if (!found)
      throw Error(
          fmt::format("optimal options: unknown solver '{}' (valid: gauss-newton, spg)", name));
  }
  ReadIfPresent(f["iterations"], o.iterations);
  ReadIfPresent(f["tolerance"], o.tolerance);
  ReadIfPresent(f["horizon"], o.horizon);
  ReadIfPresent(f["horizon_iterations"], o.horizon_iterations);
  ReadIfPresent(f["chunk_steps"], o.chunk_steps);
  ReadIfPresent(f["overlap_tolerance"], o.overlap_tolerance);
  ReadIfPresent(f["threads"], o.threads);
  Validate(o);
  return o;
}

nlohmann::json ToJson(const OptimalOptions& o) {
  return {{"solver", NameOf(o.solver)},
          {"iterations", o.iterations},
          {"tolerance", o.tolerance},
          {"horizon", o.horizon},
          {"horizon_iterations", o.horizon_iterations},
          {"chunk_steps", o.chunk_steps},
          {"overlap_tolerance", o.overlap_tolerance},
          {"threads", o.threads}};
}

std::unique_ptr<Controller> MakeOptimalController(const ControllerOptions& options) {
  Validate(options);
  return std::make_unique<OptimalController>(options);
}

int ChunkOverlap(double xi, double tolerance) {
  if (!(tolerance > 0.0 && tolerance < 1.0))
    throw Error(fmt::format("chunk overlap: tolerance must be in (0, 1), got {}", tolerance));
  if (!(xi > 0.0 && xi <= 1.0))
    throw Error(fmt::format("chunk overlap: xi must be in (0, 1], got {}", xi));
  const double keep = 1.0 - xi;
  if (keep <= 0.0) return 1;
  return std::max(1, static_cast<int>(std::ceil(std::log(tolerance) / std::log(keep) - 1e-9)));
}

Mixtures PlainShift(const Mixtures& inverse, const NozzleParams& nozzle) {
  Validate(nozzle, std::max(inverse.materials, 1));
  Mixtures u(inverse.rows(), inverse.materials);
  const std::int64_t steps = static_cast<std::int64_t>(inverse.rows());
  for (std::int64_t t = 0; t < steps; ++t) {
    const std::int64_t src = std::min(steps - 1, t + nozzle.delay);
    const auto row = inverse.row(static_cast<std::size_t>(src));
    std::copy(row.begin(), row.end(), u.row(static_cast<std::size_t>(t)).begin());
  }
  return u;
}

double TrajectoryObjective(const KubelkaMunk& km, const NozzleParams& nozzle,
                           std::span<const float> target_lab, const Mixtures& u,
                           Mixtures* gradient) {
  return TrajectoryObjective(km, nozzle, target_lab, {}, u, gradient);
}

double TrajectoryObjective(const KubelkaMunk& km, const NozzleParams& nozzle,
                           std::span<const float> target_lab, std::span<const float> weight,
                           const Mixtures& u, Mixtures* gradient) {
  CheckInputs(km, nozzle, target_lab, weight, u);
  return DispatchMaterials(km.materials(), [&](auto k) {
    constexpr int N = decltype(k)::value;
    const Model mo = MakeModel(km, nozzle);
    const PathProblem pp = MakePathProblem<N>(mo, nozzle, target_lab, weight);
    if (!gradient) {
      double state[N];
      std::copy(pp.chamber0.begin(), pp.chamber0.end(), state);
      return pp.fixed_objective + StreamObjective<N>(mo, pp, u.w.data(), 0, pp.rows, state);
    }
    *gradient = Mixtures(u.rows(), N);  // zero: the last n commands reach no pixel
    const Window win{pp.rows, pp.target, pp.chamber0.data(), pp.weight};
    double* g = gradient->w.data();
    const double j = pp.fixed_objective + Evaluate<N>(mo, win, u.w.data(), g);
    Adjoint<N>(mo, pp.rows, g, g);  // in place: each row is read before it is written
    return j;
  });
}

Mixtures OptimizeCommands(const KubelkaMunk& km, const NozzleParams& nozzle,
                          std::span<const float> target_lab, const Mixtures& warm_start,
                          const OptimalOptions& options, OptimalStats* stats,
                          const OptimalProgressFn& progress) {
  return OptimizeCommands(km, nozzle, target_lab, {}, warm_start, options, stats, progress);
}

Mixtures OptimizeCommands(const KubelkaMunk& km, const NozzleParams& nozzle,
                          std::span<const float> target_lab, std::span<const float> weight,
                          const Mixtures& warm_start, const OptimalOptions& options,
                          OptimalStats* stats, const OptimalProgressFn& progress) {
  CheckInputs(km, nozzle, target_lab, weight, warm_start);
  CheckOptions(options, nozzle);
  return DispatchMaterials(km.materials(), [&](auto k) {
    constexpr int N = decltype(k)::value;
    if (options.solver == OptimalSolver::kSpg)
      return Optimize<N, SpgSolver<N>>(km, nozzle, target_lab, weight, warm_start, options, stats,
                                       progress);
    return Optimize<N, GaussNewtonSolver<N>>(km, nozzle, target_lab, weight, warm_start, options,
                                             stats, progress);
  });
}

}  // namespace fusedep
