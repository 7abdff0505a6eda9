// The print simulator: a command sequence through the nozzle and Kubelka-Munk into a canvas.
//
// Simulate runs the nozzle (print/nozzle.h) over the commands u (path order, T x N), colours each
// deposited mixture M_t with Kubelka-Munk, and scatters the colours into the raster: the same
// model that scores every controller (DESIGN.md, "Canvas and quality").
//
// Exactness and determinism. The path is cut into fixed chunks of kSimulateChunk steps (a
// constant, not a function of the thread count). A cheap sequential first pass runs the nozzle
// recursion without storing, keeping only the chamber at each chunk start; each chunk then
// restarts from that true state, so the chunked, parallel run repeats the sequential recursion's
// arithmetic operation for operation: `deposited` equals NozzleForward<double> (and a
// NozzleState stepped command by command) bit for bit, and nothing depends on the number of
// threads. The sequential pass costs about 4 cycles a step and runs on one thread ahead of the
// others, which start each chunk as soon as its start state is known.
//
// Colour. KubelkaMunk's bulk reflectance, then CIELAB and sRGB in double precision with an
// inlined, vectorisable cube root accurate to about one double ulp (and sRGB's 1/2.4 power as
// cbrt(l)^(5/4), since 1/2.4 = 5/12), rounded to float once at the end. The float outputs thus
// equal those of the library's scalar path (color::LinearToLab / LinearToSrgb, as GamutMap::Map
// uses) except, rarely, in the last bit.
#pragma once
#include <cstdint>
#include <span>
#include <vector>

#include "color/kubelka_munk.h"
#include "color/mixture.h"
#include "image/image.h"
#include "print/nozzle.h"
#include "print/path.h"

namespace fusedep {

// Steps per simulation chunk (the unit of parallel work).
inline constexpr std::int64_t kSimulateChunk = 4096;

// A simulated print. A part that Simulate was not asked for (CanvasParts) is empty.
struct Canvas {
  int width = 0;
  int height = 0;
  Mixtures deposited;       // M_t, path order: T x N, one row per step
  std::vector<float> srgb;  // raster order, width x height x 3, sRGB in [0, 1] (up to rounding)
  std::vector<float> lab;   // raster order, width x height x 3, CIELAB (D65)
};

// Which parts of a Canvas Simulate computes. A part not asked for is left empty and costs
// nothing: an image needs only srgb (the CIELAB conversion is about a third of a step, and the
// deposited mixtures are 40 bytes a step of memory traffic). The parts computed do not depend on
// which others are.
struct CanvasParts {
  bool deposited = true;
  bool srgb = true;
  bool lab = true;
};

// The sRGB raster alone (what print.png and `fusedep simulate` need).
inline constexpr CanvasParts kSrgbOnly{false, true, false};

// Simulates `commands` (path order, path.steps() rows of km.materials() values; rows should lie
// on the simplex, which is not checked) along `path` through the nozzle and Kubelka-Munk.
// `threads` <= 0 means all cores; the result does not depend on it. Throws Error if the nozzle
// parameters are invalid or the commands do not match the path or the materials.
Canvas Simulate(const Path& path, const Mixtures& commands, const KubelkaMunk& km,
                const NozzleParams& nozzle, int threads = 0, CanvasParts parts = {});

// The same into an existing canvas, reusing its buffers when the sizes match (no allocation, no
// page faults: the form for repeated simulation, e.g. benchmarks and training loops).
void Simulate(const Path& path, const Mixtures& commands, const KubelkaMunk& km,
              const NozzleParams& nozzle, Canvas& canvas, int threads = 0, CanvasParts parts = {});

// The colours of `rows` mixtures (w: rows x N, row-major) as float sRGB and CIELAB (rows x 3
// each, in the order of the input), with exactly the arithmetic Simulate uses. Either output may
// be empty (not computed); a non-empty one must hold rows x 3 values, or Error is thrown.
void MixtureColors(const KubelkaMunk& km, std::span<const double> w, std::span<float> srgb,
                   std::span<float> lab);

// An 8-bit image from a float sRGB raster (width x height x 3): each value becomes
// round(clamp(v, 0, 1) * 255), rounding halves away from zero, NaN as 0. This is how print.png is
// written, so re-simulating the written feed rates reproduces the PNG bit for bit.
Image QuantizeSrgb(std::span<const float> srgb, int width, int height);

}  // namespace fusedep
