// The optimal controller's options: part of the planners' options tree (ControllerOptions).
#pragma once
#include <cstdint>
#include <nlohmann/json_fwd.hpp>

namespace fusedep {

// The solver (docs/optimal.md compares them).
enum class OptimalSolver {
  kGaussNewton,  // projected Gauss-Newton with an exact Riccati step (the default)
  kSpg,          // spectral projected gradient
};

struct OptimalOptions {
  OptimalSolver solver = OptimalSolver::kGaussNewton;
  // Solver iterations at most, per chunk (full optimum).
  int iterations = 200;
  // Stop when an iteration lowers the objective by less than this fraction of it.
  double tolerance = 1e-5;
  // Receding horizon H in pixels (control/optimal.h); 0 optimises over the whole path.
  int horizon = 0;
  // Solver iterations per receding-horizon window.
  int horizon_iterations = 3;
  // Commands per parallel chunk; 0 solves the whole path as one problem (no split).
  std::int64_t chunk_steps = 4096;
  // Neglected influence across a chunk boundary: sets the overlap (ChunkOverlap).
  double overlap_tolerance = 1e-6;
  // Threads for the chunks; 0 uses all cores. The result does not depend on it.
  int threads = 0;
};

// JSON: {"solver": "gauss-newton" | "spg", "iterations": 200, "tolerance": 1e-5, "horizon": 0,
// "horizon_iterations": 3, "chunk_steps": 4096, "overlap_tolerance": 1e-6, "threads": 0}; every
// key optional with the default shown. Throws Error for unknown keys, wrong types or values out
// of range (the checks of OptimizeCommands, except horizon vs the nozzle delay, which needs the
// nozzle). Defined in optimal.cpp.
OptimalOptions OptimalOptionsFromJson(const nlohmann::json& json);
nlohmann::json ToJson(const OptimalOptions& options);
void Validate(const OptimalOptions& options);

}  // namespace fusedep
