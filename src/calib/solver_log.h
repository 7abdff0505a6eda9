// Keeps the solver's own log off the terminal: Ceres logs through glog on stderr (a warning per
// solve when more threads are asked for than its build supports, and its progress), and the
// library never prints (docs/architecture.md).
#pragma once

namespace fusedep {

// Raises glog's thresholds so that only a fatal message (a bug: glog then aborts) is printed.
// Idempotent and thread-safe; every Ceres solve of calib/ calls it first.
void QuietSolverLog();

}  // namespace fusedep
