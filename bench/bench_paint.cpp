// Benchmarks of fusedep paint on a synthetic 1 M-move slice (a 100 mm tall cylinder at 0.2 mm
// layers: two perimeters of 720 segments, rectilinear infill, retractions and travel per
// layer): the reader and writer alone, and the whole pipeline with delay and with optimal, in
// one process, colour bands along Z; and with delay from a textured mesh of the cylinder (256
// segments, 128 rings: 65 k triangles, as dense as a scanned model's; a 64 x 32 px texture of
// vertical bands), against the same pipeline with the gradient. Counters: moves, steps, and peak
// resident memory so far (MiB).
//
// Run with 2 threads (OMP_NUM_THREADS=2) for the 2-core figures.
#include <benchmark/benchmark.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>

#include "bench_support.h"
#include "control/optimal.h"
#include "image/image.h"
#include "paint/paint.h"

namespace fusedep {
namespace {

constexpr int kLayers = 500;    // 100 mm at 0.2 mm
constexpr int kSegments = 720;  // per perimeter loop
constexpr int kInfillLines = 270;

void Append(std::string& out, const char* fmt_text, double a, double b, double e) {
  char buf[96];
  std::snprintf(buf, sizeof buf, fmt_text, a, b, e);
  out += buf;
}

const std::string& SyntheticGcode() {
  static const std::string text = [] {
    std::string g = "; synthetic slice for bench_paint\nG21\nG90\nM83\nG92 E0\n";
    const double cx = 110, cy = 110, area = 0.25 * std::numbers::pi * 1.75 * 1.75;
    const double bead = 0.45 * 0.2 / area;  // mm of filament per mm of bead
    for (int l = 0; l < kLayers; ++l) {
      g += ";LAYER_CHANGE\n;Z:" + std::to_string(0.2 * (l + 1)) + "\n";
      Append(g, "G1 Z%.3f F7800\n", 0.2 * (l + 1), 0, 0);
      for (int p = 0; p < 2; ++p) {
        g += p == 0 ? ";TYPE:Perimeter\n" : ";TYPE:External perimeter\n";
        const double r = p == 0 ? 19.55 : 20.0;
        Append(g, "G1 X%.3f Y%.3f F9000\nG1 E%.5f F2400\nG1 F1800\n", cx + r, cy, 0.8);
        const double seg = 2 * std::numbers::pi * r / kSegments;
        for (int k = 1; k <= kSegments; ++k) {
          const double a = 2 * std::numbers::pi * k / kSegments;
          Append(g, "G1 X%.3f Y%.3f E%.5f\n", cx + r * std::cos(a), cy + r * std::sin(a),
                 seg * bead);
        }
        g += "G1 E-.8 F2400\n";
      }
      g += ";TYPE:Internal infill\n";
      for (int k = 0; k < kInfillLines; ++k) {
        const double y = cy - 19 + 38.0 * k / kInfillLines;
        const double half = std::sqrt(std::max(0.0, 19.0 * 19.0 - (y - cy) * (y - cy)));
        Append(g, "G1 X%.3f Y%.3f E%.5f\n", cx + (k % 2 ? half : -half), y, 0.0);
        Append(g, "G1 X%.3f Y%.3f E%.5f\n", cx + (k % 2 ? -half : half), y, 2 * half * bead * 0.15);
      }
    }
    return g;
  }();
  return text;
}

void Report(benchmark::State& state, const Toolpath& tp, std::int64_t steps) {
  state.counters["moves"] = static_cast<double>(tp.moves.size());
  state.counters["steps"] = static_cast<double>(steps);
  state.counters["peak_rss_MiB"] = bench::PeakRssBytes() / bench::kMiB;
}

void BM_PaintReadWrite(benchmark::State& state) {
  const std::string& text = SyntheticGcode();
  for (auto _ : state) {
    const Toolpath tp = ReadToolpath(text);
    const double area = 0.25 * std::numbers::pi * 1.75 * 1.75;
    const auto cumulative = CumulativeVolume(tp, area);
    const auto steps = static_cast<std::size_t>(std::ceil(cumulative.back() / 0.5));
    Mixtures u(steps, 5);
    for (std::size_t t = 0; t < steps; ++t) u.row(t)[(t / 50) % 5] = 1.0;  // a change a layer
    PaintWriterOptions o;
    o.material_names = {"c", "m", "y", "k", "w"};
    const std::string out = WritePaintedGcode(tp, cumulative, 0.5, u, o);
    benchmark::DoNotOptimize(out.data());
    Report(state, tp, static_cast<std::int64_t>(steps));
  }
}

// A textured mesh of the synthetic cylinder (its outer surface: the external perimeter's centre
// line at r = 20 mm is half a bead inside it) in a temporary folder, once; returns the OBJ.
const std::string& CylinderMesh() {
  static const std::string obj = [] {
    const auto dir = std::filesystem::temp_directory_path() / "fusedep-bench-mesh";
    std::filesystem::create_directories(dir);
    Image tex;
    tex.width = 64;
    tex.height = 32;
    tex.rgb.resize(tex.Pixels() * 3);
    for (std::size_t i = 0; i < tex.Pixels(); ++i) {
      const int band = static_cast<int>(i % 64) / 16;
      const std::uint8_t c[4][3] = {{230, 30, 30}, {240, 210, 40}, {30, 60, 230}, {30, 170, 70}};
      for (int k = 0; k < 3; ++k) tex.rgb[i * 3 + k] = c[band][k];
    }
    SavePng(dir / "bands.png", tex);
    std::ofstream(dir / "cylinder.mtl") << "newmtl side\nKd 1 1 1\nmap_Kd bands.png\n";
    constexpr int kSeg = 256, kRings = 128;
    const double r = 20.225, h = 100.0;
    std::string o = "mtllib cylinder.mtl\n";
    for (int i = 0; i <= kRings; ++i)
      for (int k = 0; k <= kSeg; ++k) {
        const double a = 2 * std::numbers::pi * k / kSeg;
        Append(o, "v %.4f %.4f %.4f\n", 110 + r * std::cos(a), 110 + r * std::sin(a),
               h * i / kRings);
        Append(o, "vt %.5f %.5f %.1f\n", double(k) / kSeg, double(i) / kRings, 0);
      }
    o += "usemtl side\n";
    for (int i = 0; i < kRings; ++i)
      for (int k = 0; k < kSeg; ++k) {
        const int a = i * (kSeg + 1) + k + 1, b = a + 1, c = a + kSeg + 2, d = a + kSeg + 1;
        o += "f " + std::to_string(a) + "/" + std::to_string(a) + " " + std::to_string(b) + "/" +
             std::to_string(b) + " " + std::to_string(c) + "/" + std::to_string(c) + "\n";
        o += "f " + std::to_string(a) + "/" + std::to_string(a) + " " + std::to_string(c) + "/" +
             std::to_string(c) + " " + std::to_string(d) + "/" + std::to_string(d) + "\n";
      }
    std::ofstream(dir / "cylinder.obj") << o;
    return (dir / "cylinder.obj").string();
  }();
  return obj;
}

void PaintWith(benchmark::State& state, const std::string& planner,
               const std::string& color = "gradient:z:#e02020,#f0d020,#2040e0,#20a040") {
  const std::string& text = SyntheticGcode();
  const GamutMap& gamut = bench::DefaultGamut();
  for (auto _ : state) {
    const Toolpath tp = ReadToolpath(text);
    const auto source = MakeColorSource(color, ObjectBox(tp));
    PaintSettings s;
    s.planner = planner;
    const PaintResult r =
        Paint(tp, *source, gamut, bench::DefaultMaterials().Names(), VolumeNozzle{}, s);
    benchmark::DoNotOptimize(r.gcode.data());
    Report(state, tp, r.metrics["steps"].get<std::int64_t>());
  }
}

void BM_PaintDelay(benchmark::State& state) { PaintWith(state, "delay"); }
void BM_PaintOptimal(benchmark::State& state) { PaintWith(state, "optimal"); }
void BM_PaintMeshDelay(benchmark::State& state) {
  PaintWith(state, "delay", "mesh:" + CylinderMesh() + ":0,0,0");
}

BENCHMARK(BM_PaintReadWrite)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK(BM_PaintDelay)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK(BM_PaintOptimal)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK(BM_PaintMeshDelay)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

}  // namespace
}  // namespace fusedep

BENCHMARK_MAIN();
