// The print simulator: chunked exact nozzle recursion, vectorised Kubelka-Munk colour, scatter.
#include "print/simulate.h"

#include <fmt/format.h>
#include <omp.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>
#include <functional>
#include <system_error>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

#include "color/color_space.h"
#include "print/nozzle_kernel.h"
#include "util/error.h"

namespace fusedep {
namespace {

// Mixtures coloured per call of the bulk Kubelka-Munk (each call has a fixed overhead, so not
// too few; its double reflectances, 96 KiB, stay in L2).
constexpr std::size_t kColorBlock = static_cast<std::size_t>(kSimulateChunk);

// Branch-free select (c ? a : b): both sides are computed, so loops over it vectorise without
// the compiler having to speculate divisions.
inline double Select(bool c, double a, double b) {
  const std::uint64_t mask = std::uint64_t{0} - static_cast<std::uint64_t>(c);
  return std::bit_cast<double>((std::bit_cast<std::uint64_t>(a) & mask) |
                               (std::bit_cast<std::uint64_t>(b) & ~mask));
}

// Cube root of t > 0 to about one double ulp (max relative error 9e-16 on [5e-4, 1.5]), with no
// library call or branch so that loops over it vectorise. Start: a bit trick on the float
// exponent (bits / 3 plus about (127 - 127/3) << 23; the constant minimises the guess's maximum
// relative error, 3.2%); then three Halley steps y <- y (y^3 + 2t) / (2 y^3 + t), each about
// cubing the error. (Measured faster than a division-free Newton iteration for t^(-1/3).)
inline double Cbrt(double t) {
  constexpr std::uint32_t kMagic = 709953301u;
  const float f = static_cast<float>(t);
  double y =
      static_cast<double>(std::bit_cast<float>(std::bit_cast<std::uint32_t>(f) / 3u + kMagic));
  for (int k = 0; k < 3; ++k) {
    const double y3 = y * y * y;
    y = y * (y3 + 2.0 * t) / (2.0 * y3 + t);
  }
  return y;
}

// x^(-1/4) for x in about [0.1, 1] (cube roots of sRGB's power segment), multiplications only
// (std::sqrt would not vectorise while it may set errno): a bit-trick guess (max error 3.1%) and
// four Newton steps y <- y (5 - x y^4) / 4, each about squaring the error (max 3e-16 after four).
inline double InverseFourthRoot(double x) {
  // The biased exponent divided by -4 is 1278.75 << 52 minus bits / 4; the constant is that,
  // lowered to minimise the guess's maximum relative error over [1/8, 1].
  constexpr std::uint64_t kMagic = 0x4FEB0C0000000000ull;
  double y = std::bit_cast<double>(kMagic - (std::bit_cast<std::uint64_t>(x) >> 2));
  for (int k = 0; k < 4; ++k) {
    const double y2 = y * y;
    y = y * (5.0 - x * (y2 * y2)) * 0.25;
  }
  return y;
}

// color::LabF (CIE 15:2004) with the fast cube root.
inline double LabF(double t) {
  constexpr double d = color::kLabDelta;
  return Select(t > d * d * d, Cbrt(t), t * (1.0 / (3 * d * d)) + 4.0 / 29.0);
}

// color::LinearToSrgb (IEC 61966-2-1) with l^(1/2.4) = l^(5/12) = c^(5/4) = c * c * y^3, where
// c = cbrt(l) and y = c^(-1/4).
inline double LinearToSrgb(double l) {
  const double c = Cbrt(l);
  const double y = InverseFourthRoot(c);
  return Select(l <= 0.0031308, l * 12.92, 1.055 * (c * c * (y * y * y)) - 0.055);
}

// Linear-sRGB reflectances (rows x 3) -> float sRGB and CIELAB (D65, as color::LinearToLab).
void ColorsFromReflectance(const double* lin, std::size_t rows, float* srgb, float* lab) {
  if (lab) {
#pragma omp simd
    for (std::size_t p = 0; p < rows; ++p) {
      const double r = lin[3 * p], g = lin[3 * p + 1], b = lin[3 * p + 2];
      // color::LinearToXyz, written out on scalars (an array temporary blocks vectorisation).
      constexpr auto& m = color::kLinearSrgbToXyz;
      const double x = m[0][0] * r + m[0][1] * g + m[0][2] * b;
      const double y = m[1][0] * r + m[1][1] * g + m[1][2] * b;
      const double z = m[2][0] * r + m[2][1] * g + m[2][2] * b;
      const double fx = LabF(x * (1.0 / color::kD65White[0]));
      const double fy = LabF(y * (1.0 / color::kD65White[1]));
      const double fz = LabF(z * (1.0 / color::kD65White[2]));
      lab[3 * p] = static_cast<float>(116.0 * fy - 16.0);
      lab[3 * p + 1] = static_cast<float>(500.0 * (fx - fy));
      lab[3 * p + 2] = static_cast<float>(200.0 * (fy - fz));
    }
  }
  if (srgb) {
#pragma omp simd
    for (std::size_t i = 0; i < rows * 3; ++i) srgb[i] = static_cast<float>(LinearToSrgb(lin[i]));
  }
}

// Colours `rows` mixtures at w: bulk Kubelka-Munk into the scratch `lin` (rows x 3 doubles), then
// sRGB and CIELAB (either may be null).
void ColorRows(const KubelkaMunk& km, const double* w, std::size_t rows, double* lin, float* srgb,
               float* lab) {
  const std::size_t n = static_cast<std::size_t>(km.materials());
  km.Reflectance(std::span<const double>(w, rows * n), std::span<double>(lin, rows * 3));
  ColorsFromReflectance(lin, rows, srgb, lab);
}

// Calls f(std::integral_constant<int, K>) with K = materials (KubelkaMunk allows 2 to 8), so
// the nozzle's per-step loop has a compile-time length.
template <class F>
void DispatchMaterials(int materials, F&& f) {
  nozzle_kernel::DispatchMaterials<2>(materials, f, [materials] {
    throw Error(
        fmt::format("simulate: {} materials is not supported (2 to {})", materials, kMaxMaterials));
  });
}

// The nozzle recursion over steps [begin, end), starting from the chamber `state` (the mixture
// deposited at begin - 1), which it leaves at the mixture deposited at end - 1. Writes the row
// deposited at step t to m + (t - begin) * kN when m is non-null. The step is written exactly as
// in NozzleForward (nozzle_kernel::MixRow of the previous chamber and the command `delay` steps
// back, or the default mixture before step `delay`), so both produce the same bits.
template <int kN>
void NozzleRange(std::int64_t begin, std::int64_t end, int delay, double keep, double xi,
                 const double* def, const double* u, double* state, double* m) {
  double prev[kN];
  for (int i = 0; i < kN; ++i) prev[i] = state[i];
  for (std::int64_t t = begin; t < end; ++t) {
    const double* src = t < delay ? def : u + (t - delay) * kN;
    double out[kN];
    nozzle_kernel::MixRow<double, kN>(prev, src, out, kN, keep, xi);
    for (int i = 0; i < kN; ++i) prev[i] = out[i];
    if (m)
      for (int i = 0; i < kN; ++i) m[(t - begin) * kN + i] = out[i];
  }
  for (int i = 0; i < kN; ++i) state[i] = prev[i];
}

// Copies a chunk's colours (path order, 3 values a step) to their pixels of the raster.
inline void Scatter(const float* from, const std::int64_t* order, std::size_t len, float* raster) {
  for (std::size_t s = 0; s < len; ++s) {
    float* px = raster + order[s] * 3;
    px[0] = from[3 * s];
    px[1] = from[3 * s + 1];
    px[2] = from[3 * s + 2];
  }
}

}  // namespace

void MixtureColors(const KubelkaMunk& km, std::span<const double> w, std::span<float> srgb,
                   std::span<float> lab) {
  const std::size_t n = static_cast<std::size_t>(km.materials());
  if (w.size() % n != 0)
    throw Error(
        fmt::format("mixture colours: {} values is not a multiple of {} materials", w.size(), n));
  const std::size_t rows = w.size() / n;
  for (auto out : {srgb, lab})
    if (!out.empty() && out.size() != rows * 3)
      throw Error(fmt::format("mixture colours: output holds {} values, expected {} ({} x 3)",
                              out.size(), rows * 3, rows));
  std::vector<double> lin(std::min(kColorBlock, rows) * 3);
  for (std::size_t base = 0; base < rows; base += kColorBlock) {
    const std::size_t len = std::min(kColorBlock, rows - base);
    ColorRows(km, w.data() + base * n, len, lin.data(),
              srgb.empty() ? nullptr : srgb.data() + base * 3,
              lab.empty() ? nullptr : lab.data() + base * 3);
  }
}

Canvas Simulate(const Path& path, const Mixtures& commands, const KubelkaMunk& km,
                const NozzleParams& nozzle, int threads, CanvasParts parts) {
  Canvas canvas;
  Simulate(path, commands, km, nozzle, canvas, threads, parts);
  return canvas;
}

void Simulate(const Path& path, const Mixtures& commands, const KubelkaMunk& km,
              const NozzleParams& nozzle, Canvas& canvas, int threads, CanvasParts parts) {
  const int n = km.materials();
  const std::vector<double> def = ResolvedDefaultMixture(nozzle, n);  // validates
  if (commands.materials != n)
    throw Error(fmt::format("simulate: commands have {} materials, the materials file has {}",
                            commands.materials, n));
  const std::int64_t steps = path.steps();
  if (static_cast<std::int64_t>(commands.rows()) != steps)
    throw Error(fmt::format("simulate: {} commands for a path of {} steps ({} x {})",
                            commands.rows(), steps, path.width(), path.height()));
  canvas.width = path.width();
  canvas.height = path.height();
  // Every value asked for is overwritten below; resize keeps the buffers of a canvas being
  // reused, clear empties a part not asked for (keeping its capacity).
  auto size = [](auto& v, bool wanted, std::size_t values) {
    if (wanted) {
      v.resize(values);
    } else {
      v.clear();
    }
  };
  canvas.deposited.materials = n;
  size(canvas.deposited.w, parts.deposited, static_cast<std::size_t>(steps) * n);
  size(canvas.srgb, parts.srgb, static_cast<std::size_t>(steps) * 3);
  size(canvas.lab, parts.lab, static_cast<std::size_t>(steps) * 3);
  if (steps == 0 || !(parts.deposited || parts.srgb || parts.lab)) return;
  const bool colour = parts.srgb || parts.lab;

  const double keep = 1.0 - nozzle.xi;  // as NozzleForward computes it
  const double xi = nozzle.xi;
  const std::int64_t chunks = (steps + kSimulateChunk - 1) / kSimulateChunk;
  // Two passes, overlapped. Pass 1 (sequential, storing only the boundaries) runs the recursion
  // ahead and publishes the chamber before each chunk; pass 2 (parallel over chunks) reruns each
  // chunk's recursion from its true start, colours the deposit and scatters it into the raster.
  // The calling thread runs pass 1 first (about 4 cycles a step, so it stays far ahead) and then
  // joins pass 2; a chunk is started only once its start has been published. A thread that has just
  // run chunk c - 1 starts chunk c from its own end state, which is the same value; so with one
  // thread there is no pass 1 at all.
  std::vector<double> starts(static_cast<std::size_t>(chunks) * n);
  std::copy(def.begin(), def.end(), starts.begin());
  std::atomic<std::int64_t> published{1};  // chunks whose start state is in `starts`
  std::atomic<std::int64_t> next{0};       // the next chunk to hand out in pass 2
  if (threads <= 0) threads = omp_get_max_threads();
  const std::int64_t* order = path.order().data();
  double* m = parts.deposited ? canvas.deposited.w.data() : nullptr;
  float* out_srgb = parts.srgb ? canvas.srgb.data() : nullptr;
  float* out_lab = parts.lab ? canvas.lab.data() : nullptr;
  // The team is the calling thread and `helpers` std::threads (not an OpenMP team: on a busy
  // machine OpenMP's spinning waits, between and at the end of parallel regions, were measured to
  // cost a third more CPU time than the work itself). Scratch is allocated before any thread
  // starts, so that nothing in a thread throws. A helper that cannot be started is simply not
  // there: the chunks are handed out dynamically.
  const int team = static_cast<int>(std::min<std::int64_t>(threads, chunks));
  struct Scratch {
    std::vector<double> m,
        lin;  // the chunk's deposit (if the canvas does not keep it), reflectances
    std::vector<float> srgb, lab;  // its colours in path order
  };
  std::vector<Scratch> scratch(static_cast<std::size_t>(team));
  for (Scratch& sc : scratch) {
    sc.m.resize(m || !colour ? 0 : kSimulateChunk * n);
    sc.lin.resize(colour ? kSimulateChunk * 3 : 0);
    sc.srgb.resize(out_srgb ? kSimulateChunk * 3 : 0);
    sc.lab.resize(out_lab ? kSimulateChunk * 3 : 0);
  }
  auto pass1 = [&] {
    DispatchMaterials(n, [&](auto k) {
      constexpr int kN = decltype(k)::value;
      double state[kN];
      std::copy(def.begin(), def.end(), state);
      for (std::int64_t c = 1; c < chunks; ++c) {
        NozzleRange<kN>((c - 1) * kSimulateChunk, c * kSimulateChunk, nozzle.delay, keep, xi,
                        def.data(), commands.w.data(), state, nullptr);
        std::copy(state, state + kN, starts.begin() + c * kN);
        published.store(c + 1, std::memory_order_release);
      }
    });
  };
  auto pass2 = [&](Scratch& sc) {
    double carry[kMaxMaterials];  // the chamber after this thread's previous chunk
    std::int64_t last = -1;       // that chunk
    for (std::int64_t c = next.fetch_add(1); c < chunks; c = next.fetch_add(1)) {
      const bool carried = c > 0 && c == last + 1;
      if (!carried)
        while (published.load(std::memory_order_acquire) <= c) std::this_thread::yield();
      const std::int64_t begin = c * kSimulateChunk;
      const std::int64_t end = std::min(steps, begin + kSimulateChunk);
      const std::size_t len = static_cast<std::size_t>(end - begin);
      double* mc = m ? m + begin * n : sc.m.data();
      DispatchMaterials(n, [&](auto k) {
        constexpr int kN = decltype(k)::value;
        if (!carried) std::copy(starts.begin() + c * kN, starts.begin() + (c + 1) * kN, carry);
        NozzleRange<kN>(begin, end, nozzle.delay, keep, xi, def.data(), commands.w.data(), carry,
                        mc);
      });
      last = c;
      if (!colour) continue;
      ColorRows(km, mc, len, sc.lin.data(), out_srgb ? sc.srgb.data() : nullptr,
                out_lab ? sc.lab.data() : nullptr);
      if (out_srgb) Scatter(sc.srgb.data(), order + begin, len, out_srgb);
      if (out_lab) Scatter(sc.lab.data(), order + begin, len, out_lab);
    }
  };
  std::vector<std::thread> helpers;
  helpers.reserve(static_cast<std::size_t>(team - 1));
  for (int id = 1; id < team; ++id) {
    try {
      helpers.emplace_back(pass2, std::ref(scratch[static_cast<std::size_t>(id)]));
    } catch (const std::system_error&) {
      break;  // fewer threads, same result
    }
  }
  if (!helpers.empty()) pass1();  // alone, the calling thread carries the chamber itself
  pass2(scratch[0]);
  for (std::thread& h : helpers) h.join();
}

Image QuantizeSrgb(std::span<const float> srgb, int width, int height) {
  CheckImageSize(width, height, "quantised canvas");
  const std::size_t values = static_cast<std::size_t>(width) * height * 3;
  if (srgb.size() != values)
    throw Error(fmt::format("quantise: {} values for a {} x {} RGB image (expected {})",
                            srgb.size(), width, height, values));
  Image image;
  image.width = width;
  image.height = height;
  image.rgb.resize(values);
  for (std::size_t i = 0; i < values; ++i) {
    const float v = srgb[i];
    const float clamped = v > 0.0f ? (v < 1.0f ? v : 1.0f) : 0.0f;  // NaN -> 0
    image.rgb[i] = static_cast<std::uint8_t>(std::lround(clamped * 255.0f));
  }
  return image;
}

}  // namespace fusedep
