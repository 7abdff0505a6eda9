// Benchmarks of the optimal controller on a 1000 x 1000 print: time to converge, the objective
// after K iterations, and the gradient kernel, each beside a baseline in the same run.
//
// Images: "photo" is data/samples/astronaut.png resized to 1000 px wide (FUSEDEP_BENCH_IMAGE
// picks another file), as in bench_color; "mosaic" tiles 250 x 250 crops of the three bundled
// samples at their own resolution (4 x 4 tiles), so that it keeps the photographs' detail and
// adds hard edges between tiles. Gamut table: the default options, from the usual cache (built
// there if missing, before any timing). Warm start: the delay controller, as in the controller.
//
// Counters: J0 (warm start) and J (result) are the objective, sum of DeltaE76^2 over the path;
// psnr is of the simulated print against the gamut-mapped target; iterations is the most any
// chunk took; px_it/s is path steps x iterations per second; peak_rss_MiB is the process's
// peak resident set size during the benchmark (VmHWM, reset before it; ru_maxrss where that is
// not possible) and maxrss_MiB the process's ru_maxrss so far (all benchmarks run before, and
// the fixtures, included); x_target is the 10 s target over the measured time (above 1
// meets it).
#include <benchmark/benchmark.h>
#include <omp.h>
#include <sys/resource.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "bench_support.h"
#include "color/gamut.h"
#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "control/controller.h"
#include "control/image_job.h"
#include "control/optimal.h"
#include "eval/metrics.h"
#include "image/image.h"
#include "print/nozzle.h"
#include "print/path.h"
#include "print/simulate.h"
#include "util/files.h"

namespace fusedep {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr int kSide = 1000;

using bench::DefaultGamut;
using bench::DefaultKm;
using bench::kMiB;
using bench::PeakRssBytes;
using bench::ResetPeakRss;

fs::path SampleDir() { return DataFile("samples"); }

Image PhotoImage() {
  Image img = bench::Photo(kSide);
  img.height = std::min(img.height, kSide);  // square: rows beyond 1000 dropped
  img.rgb.resize(img.Pixels() * 3);
  return img;
}

// 4 x 4 tiles of 250 x 250 px, cycling through the samples and their crops.
Image MosaicImage() {
  const char* names[] = {"astronaut", "coffee", "chelsea"};
  std::vector<Image> samples;
  for (const char* n : names) samples.push_back(LoadImage(SampleDir() / (std::string(n) + ".png")));
  Image img;
  img.width = img.height = kSide;
  img.rgb.resize(img.Pixels() * 3);
  constexpr int kTile = 250;
  for (int ty = 0; ty < 4; ++ty)
    for (int tx = 0; tx < 4; ++tx) {
      const int k = ty * 4 + tx;
      const Image& s = samples[static_cast<std::size_t>(k) % samples.size()];
      const int ox = (k * 37) % std::max(1, s.width - kTile + 1);
      const int oy = (k * 53) % std::max(1, s.height - kTile + 1);
      for (int y = 0; y < kTile; ++y)
        for (int x = 0; x < kTile; ++x)
          for (int c = 0; c < 3; ++c) {
            const int sx = std::min(s.width - 1, ox + x), sy = std::min(s.height - 1, oy + y);
            img.rgb[(static_cast<std::size_t>(ty * kTile + y) * kSide + tx * kTile + x) * 3 + c] =
                s.rgb[(static_cast<std::size_t>(sy) * s.width + sx) * 3 + c];
          }
    }
  return img;
}

// A print job with everything it borrows, and the delay controller's commands.
struct Print {
  GamutMapped mapped;
  Path path = Path::Serpentine(1, 1);
  Job job;
  Mixtures warm;
};

Print& GetPrint(int which) {
  static std::map<int, std::unique_ptr<Print>> prints;
  auto& slot = prints[which];
  if (!slot) {
    slot = std::make_unique<Print>();
    Print& p = *slot;
    omp_set_num_threads(2);
    const Image img = which == 0 ? PhotoImage() : MosaicImage();
    p.mapped = DefaultGamut().Map(img, 2);
    p.path = Path::Serpentine(img.width, img.height);
    p.job = ImageJob(p.path, p.mapped, DefaultKm(), {});
    p.warm = MakeDelayController({})->Plan(p.job);
  }
  return *slot;
}

const char* ImageName(int which) { return which == 0 ? "photo" : "mosaic"; }

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

void ReportSolve(benchmark::State& state, const Print& p, const Mixtures& u,
                 const OptimalStats& stats, double seconds) {
  const Canvas c = Simulate(p.path, u, DefaultKm(), p.job.nozzle, 2);
  state.counters["J0"] = stats.initial_objective;
  state.counters["J"] = stats.objective;
  state.counters["psnr"] = Psnr(c.srgb, p.mapped.srgb);
  state.counters["iterations"] = stats.iterations;
  state.counters["px_it/s"] =
      static_cast<double>(p.path.steps()) * std::max(1, stats.iterations) / seconds;
  state.counters["peak_rss_MiB"] = PeakRssBytes() / kMiB;
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  state.counters["maxrss_MiB"] = static_cast<double>(usage.ru_maxrss) / 1024.0;  // kB on Linux
  state.counters["x_target"] = 10.0 / seconds;
  state.SetLabel(ImageName(static_cast<int>(state.range(0))));
}

// Times OptimizeCommands on the print with options `o` from the delay warm start and reports it.
void RunSolve(benchmark::State& state, const Print& p, const OptimalOptions& o) {
  ResetPeakRss();
  OptimalStats stats;
  Mixtures u;
  double seconds = 0;
  for (auto _ : state) {
    const auto t0 = Clock::now();
    u = OptimizeCommands(DefaultKm(), p.job.nozzle, p.job.target_lab, p.warm, o, &stats);
    seconds = Seconds(t0, Clock::now());
    benchmark::DoNotOptimize(u.w.data());
  }
  ReportSolve(state, p, u, stats, seconds);
}

// ---- Time to converge (default options: tolerance 1e-5, chunks of 4096) --------------------

// The controller's solve, chunked, with 1 or 2 threads: args (image, threads).
void BM_OptimalConverge(benchmark::State& state) {
  Print& p = GetPrint(static_cast<int>(state.range(0)));
  OptimalOptions o;
  o.threads = static_cast<int>(state.range(1));
  RunSolve(state, p, o);
}
BENCHMARK(BM_OptimalConverge)
    ->Args({0, 2})
    ->Args({0, 1})
    ->Args({1, 2})
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

// Baseline: the same solver on the whole path as one problem, one thread (no chunks).
void BM_OptimalUnsplitBaseline(benchmark::State& state) {
  Print& p = GetPrint(static_cast<int>(state.range(0)));
  OptimalOptions o;
  o.chunk_steps = 0;
  o.threads = 1;
  RunSolve(state, p, o);
}
BENCHMARK(BM_OptimalUnsplitBaseline)
    ->Arg(0)
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

// The receding horizon of 15 pixels (what the learned policy sees), 2 threads.
void BM_OptimalHorizon15(benchmark::State& state) {
  Print& p = GetPrint(static_cast<int>(state.range(0)));
  OptimalOptions o;
  o.horizon = 15;
  o.threads = 2;
  RunSolve(state, p, o);
}
BENCHMARK(BM_OptimalHorizon15)->Arg(0)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

// ---- Objective after K iterations (tolerance 0), 2 threads: args (solver, K) --------------

void BM_ObjectiveAfterIterations(benchmark::State& state) {
  Print& p = GetPrint(0);
  OptimalOptions o;
  o.solver = state.range(0) == 0 ? OptimalSolver::kGaussNewton : OptimalSolver::kSpg;
  o.iterations = static_cast<int>(state.range(1));
  o.tolerance = 0.0;
  o.threads = 2;
  OptimalStats stats;
  Mixtures u;
  double seconds = 0;
  for (auto _ : state) {
    const auto t0 = Clock::now();
    u = OptimizeCommands(DefaultKm(), p.job.nozzle, p.job.target_lab, p.warm, o, &stats);
    seconds = Seconds(t0, Clock::now());
    benchmark::DoNotOptimize(u.w.data());
  }
  state.counters["J0"] = stats.initial_objective;
  state.counters["J"] = stats.objective;
  state.counters["J/J0"] = stats.objective / stats.initial_objective;
  state.counters["seconds"] = seconds;
  state.SetLabel(state.range(0) == 0 ? "gauss-newton" : "spg");
}
BENCHMARK(BM_ObjectiveAfterIterations)
    ->Args({0, 1})
    ->Args({0, 2})
    ->Args({0, 5})
    ->Args({0, 10})
    ->Args({0, 20})
    ->Args({1, 10})
    ->Args({1, 100})
    ->Args({1, 400})
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

// ---- The objective and gradient over the whole path, one thread --------------------------

// The library's fused kernel (TrajectoryObjective with the gradient).
void BM_GradientFused(benchmark::State& state) {
  omp_set_num_threads(1);
  Print& p = GetPrint(0);
  Mixtures grad;
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        TrajectoryObjective(DefaultKm(), p.job.nozzle, p.job.target_lab, p.warm, &grad));
  }
  state.counters["px/s"] = benchmark::Counter(
      static_cast<double>(p.path.steps()) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_GradientFused)->Unit(benchmark::kMillisecond);

// Baseline: a plain per-pixel loop through the library's public pieces: NozzleForward, the
// scalar KubelkaMunk::LabJacobian per pixel, NozzleAdjoint.
void BM_GradientPerPixelLoop(benchmark::State& state) {
  omp_set_num_threads(1);
  Print& p = GetPrint(0);
  const KubelkaMunk& km = DefaultKm();
  const int n = km.materials();
  for (auto _ : state) {
    const Mixtures m = NozzleForward(p.job.nozzle, p.warm);
    Mixtures gm(m.rows(), n);
    double j = 0.0, jac[3 * kMaxMaterials];
    for (std::size_t t = 0; t < m.rows(); ++t) {
      const color::Vec3<double> lab = km.LabJacobian(m.row(t).data(), jac);
      double e[3];
      for (int c = 0; c < 3; ++c) {
        e[c] = lab[c] - p.job.target_lab[t * 3 + c];
        j += e[c] * e[c];
      }
      for (int i = 0; i < n; ++i)
        gm.w[t * n + i] = 2.0 * (jac[i] * e[0] + jac[n + i] * e[1] + jac[2 * n + i] * e[2]);
    }
    const Mixtures grad = NozzleAdjoint(p.job.nozzle, gm);
    benchmark::DoNotOptimize(j);
    benchmark::DoNotOptimize(grad.w.data());
  }
  state.counters["px/s"] = benchmark::Counter(
      static_cast<double>(p.path.steps()) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_GradientPerPixelLoop)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace fusedep

BENCHMARK_MAIN();
