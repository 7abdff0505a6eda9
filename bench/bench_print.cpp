// Benchmarks of the print simulation (nozzle + Kubelka-Munk + canvas) in path steps per second,
// beside a plain scalar loop over the same commands in the same run.
//
// Counters: `steps/s` (wall time), `x_baseline` (that rate over the scalar loop's, measured
// earlier in the same process), `x_target` (that rate over the 100 M steps/s: above 1
// meets it), and `steps/cpu_s` (steps per second of the whole process's CPU time, all threads:
// less sensitive to other programs on a shared machine than the wall-clock rate).
#include <benchmark/benchmark.h>
#include <omp.h>
#include <time.h>

#include <chrono>
#include <random>

#include "color/kubelka_munk.h"
#include "color/materials.h"
#include "print/nozzle.h"
#include "print/path.h"
#include "print/simulate.h"

namespace fusedep {
namespace {

constexpr int kSide = 1000;  // a 1000 x 1000 print, as in the target

struct Fixture {
  Materials materials = LoadMaterials(DefaultMaterialsPath());
  KubelkaMunk km{materials};
  Path path = Path::Serpentine(kSide, kSide);
  NozzleParams nozzle;  // paper values: xi 0.6, delay 5
  Mixtures commands;
  Fixture() : commands(static_cast<std::size_t>(kSide) * kSide, 5) {
    // Piecewise-constant runs of random mixtures: edges and flat regions, like an image.
    std::mt19937 rng(1);
    std::gamma_distribution<double> g(1.0, 1.0);
    std::vector<double> w(5);
    for (std::size_t t = 0; t < commands.rows(); ++t) {
      if (t % 17 == 0) {
        double s = 0;
        for (double& v : w) s += (v = g(rng));
        for (double& v : w) v /= s;
      }
      std::copy(w.begin(), w.end(), commands.row(t).begin());
    }
  }
};

Fixture& Get() {
  static Fixture f;
  return f;
}

constexpr double kTargetStepsPerSecond = 100e6;  // issue 3: >= 100 M steps/s on 2 cores

double ProcessCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

double& BaselineRate() {
  static double rate = 0;  // steps/s of the latest BM_ScalarLoop run
  return rate;
}

void ReportRates(benchmark::State& state, double steps, double wall, double cpu) {
  const double total = steps * static_cast<double>(state.iterations());
  const double rate = total / wall;
  state.counters["steps/s"] = rate;
  state.counters["steps/cpu_s"] = total / cpu;
  if (BaselineRate() > 0) state.counters["x_baseline"] = rate / BaselineRate();
  state.counters["x_target"] = rate / kTargetStepsPerSecond;
}

// Baseline: a plain scalar loop, one step at a time through the streaming nozzle and the scalar
// Kubelka-Munk and colour formulas, writing the same raster. Runs first, so that the simulator's
// benchmarks can report their ratio to it.
void BM_ScalarLoop(benchmark::State& state) {
  Fixture& f = Get();
  std::vector<float> srgb(static_cast<std::size_t>(f.path.steps()) * 3);
  NozzleState nozzle(f.nozzle, 5);
  const auto wall0 = std::chrono::steady_clock::now();
  const double cpu0 = ProcessCpuSeconds();
  for (auto _ : state) {
    nozzle.Reset();
    double m[5];
    for (std::int64_t t = 0; t < f.path.steps(); ++t) {
      nozzle.Step(f.commands.row(static_cast<std::size_t>(t)).data(), m);
      const color::Vec3<double> lin = f.km.Reflectance(m);
      const std::size_t p = static_cast<std::size_t>(f.path.PixelAt(t));
      for (int c = 0; c < 3; ++c) srgb[3 * p + c] = static_cast<float>(color::LinearToSrgb(lin[c]));
    }
    benchmark::DoNotOptimize(srgb.data());
  }
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  const double steps = static_cast<double>(f.path.steps());
  BaselineRate() = steps * static_cast<double>(state.iterations()) / wall;
  state.counters["steps/s"] = BaselineRate();
  state.counters["steps/cpu_s"] =
      steps * static_cast<double>(state.iterations()) / (ProcessCpuSeconds() - cpu0);
}
BENCHMARK(BM_ScalarLoop)->Unit(benchmark::kMillisecond)->UseRealTime();

// The library's simulator: range(0) threads; range(1) 1 for the sRGB raster alone (what `print`
// and `simulate` compute), 0 for every part of the canvas (deposited mixtures, sRGB, CIELAB).
void BM_Simulate(benchmark::State& state) {
  Fixture& f = Get();
  const int threads = static_cast<int>(state.range(0));
  const CanvasParts parts = state.range(1) ? kSrgbOnly : CanvasParts{};
  omp_set_num_threads(threads);
  Canvas canvas;
  Simulate(f.path, f.commands, f.km, f.nozzle, canvas, threads, parts);  // untimed: page faults
  const auto wall0 = std::chrono::steady_clock::now();
  const double cpu0 = ProcessCpuSeconds();
  for (auto _ : state) {
    Simulate(f.path, f.commands, f.km, f.nozzle, canvas, threads, parts);
    benchmark::DoNotOptimize(canvas.srgb.data());
  }
  ReportRates(state, static_cast<double>(f.path.steps()),
              std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count(),
              ProcessCpuSeconds() - cpu0);
}
BENCHMARK(BM_Simulate)
    ->ArgNames({"threads", "srgb_only"})
    ->Args({1, 1})
    ->Args({2, 1})
    ->Args({1, 0})
    ->Args({2, 0})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace fusedep

BENCHMARK_MAIN();
