// Gamut inversion and mapping: colour -> the mixture whose Kubelka-Munk colour is nearest in
// CIELAB, through a grid look-up table built once per materials file and cached on disk.
//
// The inverse. With N materials and 3 colour channels, the mixtures that make an in-gamut colour
// form an (N-4)-dimensional family, so the plain minimum-DeltaE problem has no unique answer.
// fusedep resolves it by a small Tikhonov term towards the uniform mixture c = (1/N, ..., 1/N):
//
//     minimise  E(w) = |Lab(KM(w)) - Lab(target)|^2 + lambda |w - c|^2   over the simplex.
//
// The term picks, within the family, the most evenly mixed member: a unique, smooth choice (it
// is strictly convex along the family), so neighbouring colours get neighbouring mixtures. It
// costs almost nothing in colour: at the optimum the residual is about lambda |w - c| / s, where
// s (~100 DeltaE per unit of mixture) is the smallest singular value of d(Lab)/dw, about 0.01
// DeltaE for lambda = 1. Out of gamut, the same problem is minimum-DeltaE clipping.
//
// The solver is projected Levenberg-Marquardt on the simplex: each step solves the damped
// Gauss-Newton system on the free coordinates with the sum-to-one constraint (a KKT system of at
// most N+1 unknowns), projects onto the simplex, and is accepted only if E falls.
//
// The LUT: a G^3 grid over the sRGB cube. Each node is solved from a fixed set of starts (the
// vertices, edge midpoints and centre of the simplex) keeping the lowest E, then smoothed by
// sweeps that re-solve every node from its six neighbours' mixtures (kept only where E falls),
// which removes isolated picks of a different local minimum. Deterministic: every sweep reads
// the previous sweep's table. Per pixel, the table is interpolated trilinearly in sRGB (a convex
// combination of mixtures stays on the simplex) and refined by a few solver iterations with a
// much smaller lambda (polish_regularization): the table has already chosen the member of the
// family, and the refinement then only closes the colour gap the selection term left (up to
// ~0.3 DeltaE where d(Lab)/dw is weak, e.g. among cyan-rich greens), moving along the family
// by a negligible amount.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "color/kubelka_munk.h"
#include "color/mixture.h"
#include "image/image.h"
#include "util/files.h"

namespace fusedep {

struct GamutOptions {
  int grid = 33;                // LUT nodes per sRGB axis
  double regularization = 1.0;  // lambda, in DeltaE^2 per unit |w - c|^2: picks the family member
  double polish_regularization = 1e-3;  // lambda of the per-pixel refinement (see above)
  int solve_iterations = 60;            // solver cap when building the LUT
  int refine_iterations = 12;           // solver cap per pixel after interpolation
  int smoothing_sweeps = 3;             // neighbour re-solve sweeps over the LUT
};

// Solver for one target colour; `w` (materials() entries, on the simplex) is the start and the
// result. Returns E(w) at the result.
double RefineInverse(const KubelkaMunk& km, const color::Vec3<double>& target_lab, double lambda,
                     int max_iterations, double* w);

// The inverse from the fixed multi-start set (no LUT). Returns E; `w` receives the mixture.
double SolveInverse(const KubelkaMunk& km, const color::Vec3<double>& target_lab, double lambda,
                    int max_iterations, double* w);

// A gamut-mapped image: per pixel (raster order) the inverse mixture and its colour.
struct GamutMapped {
  int width = 0;
  int height = 0;
  Mixtures mixtures;        // rows = pixels
  std::vector<float> lab;   // KM colour of each mixture, CIELAB
  std::vector<float> srgb;  // the same colour, sRGB in [0, 1]
};

// How LoadOrBuild obtained its table.
struct GamutCacheInfo {
  enum class Status { kLoaded, kBuilt, kRebuiltInvalid };
  Status status = Status::kBuilt;
  std::filesystem::path file;
  std::string note;  // why a cached file was rejected, or why saving failed; empty otherwise
};

class GamutMap {
 public:
  // Builds the table (seconds; progress reported in [0, 1]).
  static GamutMap Build(const Materials& materials, const GamutOptions& options,
                        const ProgressFn& progress = {});
  // Loads the table for these materials and options from `cache_dir`, or builds and saves it.
  // A cache file that is truncated, corrupt or for other materials is rebuilt, never trusted.
  static GamutMap LoadOrBuild(const Materials& materials, const GamutOptions& options,
                              const std::filesystem::path& cache_dir,
                              const ProgressFn& progress = {}, GamutCacheInfo* info = nullptr);

  // The cache key: materials file hash, options and table format version.
  static std::uint64_t CacheKey(const Materials& materials, const GamutOptions& options);
  static std::filesystem::path CacheFile(const std::filesystem::path& dir, std::uint64_t key);

  void Save(const std::filesystem::path& file) const;
  // Throws Error describing what is wrong with the file.
  static GamutMap Load(const std::filesystem::path& file, const Materials& materials,
                       const GamutOptions& options);

  // The inverse of one sRGB colour (components in [0, 1]): LUT interpolation, then refinement.
  void Invert(const color::Vec3<double>& srgb, double* w) const;
  // The inverse of a CIELAB colour (may lie outside sRGB).
  void InvertLab(const color::Vec3<double>& lab, double* w) const;
  // Trilinear interpolation of the table alone (no refinement).
  void Interpolate(const color::Vec3<double>& srgb, double* w) const;

  // Gamut-maps an 8-bit image; each distinct colour is solved once. Uses `threads` threads
  // (0: all cores).
  GamutMapped Map(const Image& image, int threads = 0) const;

  const KubelkaMunk& km() const { return km_; }
  const GamutOptions& options() const { return options_; }
  int grid() const { return options_.grid; }
  // Node (i, j, k) of the table: index ((i * G) + j) * G + k over (r, g, b).
  const std::vector<float>& table() const { return table_; }

 private:
  GamutMap(const Materials& materials, const GamutOptions& options);

  KubelkaMunk km_;
  GamutOptions options_;
  std::uint64_t key_ = 0;
  std::vector<float> table_;  // grid^3 x materials
};

// Where the LUT cache lives: $FUSEDEP_CACHE_DIR, else $XDG_CACHE_HOME/fusedep, else
// $HOME/.cache/fusedep, else a folder in the system's temporary directory.
std::filesystem::path DefaultCacheDir();

// Euclidean projection of v (n entries) onto the probability simplex, in place.
void ProjectToSimplex(double* v, int n);

}  // namespace fusedep
