// Benchmarks of the colour layer: bulk Kubelka-Munk, gamut inversion, image mapping, LUT build.
//
// Every optimised path runs beside a plain baseline in the same process, and reports its speed
// relative to that baseline as the counter `x_baseline` (the baseline's latest repetition). The
// thread count is set per benchmark: 1 for the per-core figures, 2 for the image and LUT figures.
//
// Environment: FUSEDEP_BENCH_IMAGE overrides the photo (default data/samples/astronaut.png,
// resized to 1000 px wide); the LUT comes from the usual cache (FUSEDEP_CACHE_DIR etc.).
#include <benchmark/benchmark.h>
#include <omp.h>
#include <sys/resource.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "bench_support.h"
#include "color/color_space.h"
#include "color/gamut.h"
#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "image/image.h"

namespace fusedep {
namespace {

using Clock = std::chrono::steady_clock;

using bench::DefaultKm;
using bench::DefaultMaterials;
using bench::kMiB;
using bench::MaxRssBytes;
using bench::PeakRssBytes;
using bench::ResetPeakRss;

// The table for the default materials and options (built with 2 threads if not cached).
const GamutMap& DefaultGamut() { return bench::DefaultGamut(2); }

// `rows` mixtures, uniform on the simplex (normalised exponentials), a quarter of them with one
// material zeroed so that faces of the simplex are covered too; fixed seed.
template <class T>
std::vector<T> RandomMixtures(std::size_t rows, int n, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::exponential_distribution<double> expo(1.0);
  std::vector<T> w(rows * n);
  for (std::size_t r = 0; r < rows; ++r) {
    double v[kMaxMaterials], sum = 0;
    for (int i = 0; i < n; ++i) sum += v[i] = expo(rng);
    if (r % 4 == 3) {
      sum -= v[r % n];
      v[r % n] = 0;
    }
    for (int i = 0; i < n; ++i) w[r * n + i] = static_cast<T>(v[i] / sum);
  }
  return w;
}

// The 1000 px wide photo.
const Image& Photo() {
  static const Image image = bench::Photo(1000);
  return image;
}

// `count` distinct sRGB colours drawn from the photo with a fixed stride (typical colours, not
// a uniform sample of the cube).
std::vector<color::Vec3<double>> PhotoColours(std::size_t count) {
  const Image& img = Photo();
  std::vector<color::Vec3<double>> out;
  const std::size_t pixels = img.Pixels(), stride = pixels / count;
  for (std::size_t p = 0; out.size() < count; p += stride)
    out.push_back({img.rgb[3 * (p % pixels)] / 255.0, img.rgb[3 * (p % pixels) + 1] / 255.0,
                   img.rgb[3 * (p % pixels) + 2] / 255.0});
  return out;
}

// Items per second of the latest run of each baseline, keyed by name.
std::map<std::string, double>& BaselineRates() {
  static std::map<std::string, double> rates;
  return rates;
}

// Times the benchmark loop itself, on the clock the library uses for its rates: this thread's
// CPU time for the one-thread benchmarks, wall time for those with UseRealTime.
class RateTimer {
 public:
  explicit RateTimer(bool wall = false) : wall_(wall), start_(Now()) {}
  double Seconds() const { return Now() - start_; }
  double Rate(double items) const { return items / Seconds(); }

 private:
  double Now() const {
    if (wall_) return std::chrono::duration<double>(Clock::now().time_since_epoch()).count();
    timespec t{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
  }
  bool wall_;
  double start_;
};

void ReportBaseline(const std::string& key, double rate) { BaselineRates()[key] = rate; }

void ReportAgainst(benchmark::State& state, const std::string& key, double rate) {
  const auto it = BaselineRates().find(key);
  if (it != BaselineRates().end()) state.counters["x_baseline"] = rate / it->second;
}

std::size_t UniqueColours(const Image& img) {
  std::vector<std::uint32_t> keys(img.Pixels());
  for (std::size_t p = 0; p < keys.size(); ++p)
    keys[p] = (std::uint32_t{img.rgb[3 * p]} << 16) | (std::uint32_t{img.rgb[3 * p + 1]} << 8) |
              img.rgb[3 * p + 2];
  std::sort(keys.begin(), keys.end());
  return static_cast<std::size_t>(std::unique(keys.begin(), keys.end()) - keys.begin());
}

// ---- Kubelka-Munk forward, one core --------------------------------------------------------

void BM_KmReflectanceScalarLoop(benchmark::State& state) {
  omp_set_num_threads(1);
  const KubelkaMunk& km = DefaultKm();
  const int n = km.materials();
  const std::size_t rows = static_cast<std::size_t>(state.range(0));
  const std::vector<float> w = RandomMixtures<float>(rows, n);
  std::vector<float> rgb(rows * 3);
  RateTimer timer;
  for (auto _ : state) {
    for (std::size_t r = 0; r < rows; ++r) {
      const color::Vec3<float> v = km.Reflectance(&w[r * n]);
      rgb[3 * r] = v[0];
      rgb[3 * r + 1] = v[1];
      rgb[3 * r + 2] = v[2];
    }
    benchmark::DoNotOptimize(rgb.data());
    benchmark::ClobberMemory();
  }
  const double items = static_cast<double>(state.iterations()) * rows;
  ReportBaseline("reflectance/" + std::to_string(rows), timer.Rate(items));
  state.SetItemsProcessed(static_cast<std::int64_t>(items));
}

void BM_KmReflectanceBulk(benchmark::State& state) {
  omp_set_num_threads(1);
  const KubelkaMunk& km = DefaultKm();
  const std::size_t rows = static_cast<std::size_t>(state.range(0));
  const std::vector<float> w = RandomMixtures<float>(rows, km.materials());
  std::vector<float> rgb(rows * 3);
  RateTimer timer;
  for (auto _ : state) {
    km.Reflectance(std::span<const float>(w), std::span<float>(rgb));
    benchmark::DoNotOptimize(rgb.data());
    benchmark::ClobberMemory();
  }
  const double items = static_cast<double>(state.iterations()) * rows;
  ReportAgainst(state, "reflectance/" + std::to_string(rows), timer.Rate(items));
  state.SetItemsProcessed(static_cast<std::int64_t>(items));
}

void BM_KmLabScalarLoop(benchmark::State& state) {
  omp_set_num_threads(1);
  const KubelkaMunk& km = DefaultKm();
  const int n = km.materials();
  const std::size_t rows = static_cast<std::size_t>(state.range(0));
  const std::vector<float> w = RandomMixtures<float>(rows, n);
  std::vector<float> lab(rows * 3);
  RateTimer timer;
  for (auto _ : state) {
    for (std::size_t r = 0; r < rows; ++r) {
      const color::Vec3<float> v = km.Lab(&w[r * n]);
      lab[3 * r] = v[0];
      lab[3 * r + 1] = v[1];
      lab[3 * r + 2] = v[2];
    }
    benchmark::DoNotOptimize(lab.data());
    benchmark::ClobberMemory();
  }
  const double items = static_cast<double>(state.iterations()) * rows;
  ReportBaseline("lab/" + std::to_string(rows), timer.Rate(items));
  state.SetItemsProcessed(static_cast<std::int64_t>(items));
}

void BM_KmLabBulk(benchmark::State& state) {
  omp_set_num_threads(1);
  const KubelkaMunk& km = DefaultKm();
  const std::size_t rows = static_cast<std::size_t>(state.range(0));
  const std::vector<float> w = RandomMixtures<float>(rows, km.materials());
  std::vector<float> lab(rows * 3);
  RateTimer timer;
  for (auto _ : state) {
    km.Lab(std::span<const float>(w), std::span<float>(lab));
    benchmark::DoNotOptimize(lab.data());
    benchmark::ClobberMemory();
  }
  const double items = static_cast<double>(state.iterations()) * rows;
  ReportAgainst(state, "lab/" + std::to_string(rows), timer.Rate(items));
  state.SetItemsProcessed(static_cast<std::int64_t>(items));
}

// 4096 mixtures stay in L2; 1 Mi mixtures (20 MiB in, 12 MiB out) stream from memory.
BENCHMARK(BM_KmReflectanceScalarLoop)->Arg(4096)->Arg(1 << 20);
BENCHMARK(BM_KmReflectanceBulk)->Arg(4096)->Arg(1 << 20);
BENCHMARK(BM_KmLabScalarLoop)->Arg(4096)->Arg(1 << 20);
BENCHMARK(BM_KmLabBulk)->Arg(4096)->Arg(1 << 20);

// ---- Inversion per colour, one core --------------------------------------------------------

constexpr std::size_t kInvertColours = 512;

// Baseline: the multi-start solve from scratch (what a LUT node costs), then the same polish as
// Invert, so that both produce the same kind of answer.
void BM_InvertFromScratch(benchmark::State& state) {
  omp_set_num_threads(1);
  const KubelkaMunk& km = DefaultKm();
  const GamutOptions opt;
  const auto colours = PhotoColours(kInvertColours);
  double w[kMaxMaterials];
  RateTimer timer;
  for (auto _ : state) {
    for (const auto& s : colours) {
      const color::Vec3<double> lab = color::SrgbToLab(s);
      SolveInverse(km, lab, opt.regularization, opt.solve_iterations, w);
      RefineInverse(km, lab, opt.polish_regularization, opt.refine_iterations, w);
      benchmark::DoNotOptimize(w[0]);
    }
  }
  const double items = static_cast<double>(state.iterations()) * colours.size();
  ReportBaseline("invert", timer.Rate(items));
  state.SetItemsProcessed(static_cast<std::int64_t>(items));
}

void BM_GamutInvert(benchmark::State& state) {
  omp_set_num_threads(1);
  const GamutMap& map = DefaultGamut();
  const auto colours = PhotoColours(kInvertColours);
  double w[kMaxMaterials];
  RateTimer timer;
  for (auto _ : state) {
    for (const auto& s : colours) {
      map.Invert(s, w);
      benchmark::DoNotOptimize(w[0]);
    }
  }
  const double items = static_cast<double>(state.iterations()) * colours.size();
  ReportAgainst(state, "invert", timer.Rate(items));
  state.SetItemsProcessed(static_cast<std::int64_t>(items));
}

// The refinement alone, from the interpolated table (the part of Invert after the look-up).
void BM_RefineInverse(benchmark::State& state) {
  omp_set_num_threads(1);
  const GamutMap& map = DefaultGamut();
  const auto colours = PhotoColours(kInvertColours);
  const int n = map.km().materials();
  std::vector<double> starts(colours.size() * n);
  std::vector<color::Vec3<double>> labs;
  for (std::size_t i = 0; i < colours.size(); ++i) {
    map.Interpolate(colours[i], &starts[i * n]);
    labs.push_back(color::SrgbToLab(colours[i]));
  }
  double w[kMaxMaterials];
  RateTimer timer;
  for (auto _ : state) {
    for (std::size_t i = 0; i < colours.size(); ++i) {
      std::copy(&starts[i * n], &starts[i * n] + n, w);
      RefineInverse(map.km(), labs[i], map.options().polish_regularization,
                    map.options().refine_iterations, w);
      benchmark::DoNotOptimize(w[0]);
    }
  }
  const double items = static_cast<double>(state.iterations()) * colours.size();
  ReportAgainst(state, "invert", timer.Rate(items));
  state.SetItemsProcessed(static_cast<std::int64_t>(items));
}

BENCHMARK(BM_InvertFromScratch)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GamutInvert)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_RefineInverse)->Unit(benchmark::kMicrosecond);

// ---- Image mapping, two threads ------------------------------------------------------------

constexpr std::size_t kBaselinePixels = 1 << 16;

// Baseline: Invert every pixel of an evenly strided sample of the photo, one by one (no
// sharing of repeated colours).
void BM_MapPerPixelBaseline(benchmark::State& state) {
  omp_set_num_threads(2);
  const GamutMap& map = DefaultGamut();
  const Image& img = Photo();
  const int n = map.km().materials();
  const std::size_t stride = std::max<std::size_t>(1, img.Pixels() / kBaselinePixels);
  const std::size_t pixels = img.Pixels() / stride;
  std::vector<double> w(pixels * n);
  RateTimer timer(/*wall=*/true);
  for (auto _ : state) {
#pragma omp parallel for schedule(dynamic, 256)
    for (std::size_t i = 0; i < pixels; ++i) {
      const std::uint8_t* px = &img.rgb[3 * i * stride];
      map.Invert({px[0] / 255.0, px[1] / 255.0, px[2] / 255.0}, &w[i * n]);
    }
    benchmark::DoNotOptimize(w.data());
  }
  const double items = static_cast<double>(state.iterations()) * pixels;
  ReportBaseline("map", timer.Rate(items));
  state.SetItemsProcessed(static_cast<std::int64_t>(items));
}

void BM_GamutMapImage(benchmark::State& state) {
  omp_set_num_threads(2);
  const GamutMap& map = DefaultGamut();
  const Image& img = Photo();
  const bool reset = ResetPeakRss();
  const double rss_before = PeakRssBytes();
  RateTimer timer(/*wall=*/true);
  for (auto _ : state) {
    GamutMapped out = map.Map(img, 2);
    benchmark::DoNotOptimize(out.lab.data());
  }
  const double items = static_cast<double>(state.iterations()) * img.Pixels();
  ReportAgainst(state, "map", timer.Rate(items));
  // The target: at most 2 s for a 1000 x 1000 image once the table exists.
  state.counters["x_target"] = 2.0 / (timer.Seconds() / static_cast<double>(state.iterations()));
  state.SetItemsProcessed(static_cast<std::int64_t>(items));
  state.counters["width"] = img.width;
  state.counters["height"] = img.height;
  state.counters["unique_colours"] = static_cast<double>(UniqueColours(img));
  // Peak RSS while mapping (image and LUT resident); without a reset, of the whole process.
  state.counters["peak_rss_MiB"] = PeakRssBytes() / kMiB;
  state.counters["rss_before_MiB"] = rss_before / kMiB;
  state.counters["peak_reset"] = reset ? 1 : 0;
  state.counters["process_maxrss_MiB"] = MaxRssBytes() / kMiB;
}

BENCHMARK(BM_MapPerPixelBaseline)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GamutMapImage)->Unit(benchmark::kMillisecond)->UseRealTime();

// ---- LUT build, two threads ----------------------------------------------------------------

void BM_GamutBuild(benchmark::State& state) {
  omp_set_num_threads(2);
  const GamutOptions opt;  // grid 33
  RateTimer timer(/*wall=*/true);
  for (auto _ : state) {
    GamutMap map = GamutMap::Build(DefaultMaterials(), opt);
    benchmark::DoNotOptimize(map.table().data());
  }
  state.counters["grid"] = opt.grid;
  state.counters["nodes"] = static_cast<double>(opt.grid) * opt.grid * opt.grid;
  // The target: at most 60 s to build the table.
  state.counters["x_target"] = 60.0 / (timer.Seconds() / static_cast<double>(state.iterations()));
}

BENCHMARK(BM_GamutBuild)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

}  // namespace
}  // namespace fusedep

BENCHMARK_MAIN();
