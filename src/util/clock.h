// Wall time for the stage and plan timings fusedep reports (never part of a result).
#pragma once
#include <chrono>

namespace fusedep {

using Clock = std::chrono::steady_clock;

// Seconds since `since`, on the steady clock.
inline double SecondsSince(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

}  // namespace fusedep
