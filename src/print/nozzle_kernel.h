// The nozzle model's per-step arithmetic and a compile-time dispatch on the number of materials,
// shared by every implementation of the recursion (the batch and streaming nozzle, the simulator,
// the planners, the learning environment and its expert) so that all of them compute the same
// bits.
//
// Internal to fusedep's libraries: the public model is print/nozzle.h.
#pragma once
#include <type_traits>
#include <utility>

#include "color/materials.h"

namespace fusedep::nozzle_kernel {

// One step of the paper's eq. 2 for one material: (1 - xi) * prev + xi * in, with keep = 1 - xi
// computed once by the caller. Every recursion over the chamber goes through here.
template <class T>
inline T Mix(T keep, T prev, T xi, T in) {
  return keep * prev + xi * in;
}

// One step of the adjoint (reverse-time) recursion for one material: lambda_t = g_t + keep *
// lambda_{t+1}, the sensitivity to M_t through every later step (print/nozzle.h, NozzleAdjoint).
template <class T>
inline T AdjointMix(T keep, T next, T g) {
  return g + keep * next;
}

// The command that makes one step deposit `target` exactly from the chamber `prev`, the inverse of
// Mix: (target - keep * prev) / xi (the deadbeat; it may leave the simplex).
template <class T>
inline T Deadbeat(T keep, T prev, T xi, T target) {
  return (target - keep * prev) / xi;
}

// One step for a row of n materials in place: chamber = Mix(chamber, in).
template <class T>
inline void MixInPlace(T* chamber, const T* in, int n, T keep, T xi) {
  for (int i = 0; i < n; ++i) chamber[i] = Mix(keep, chamber[i], xi, in[i]);
}

// One step for a row of kN materials (n when kN == 0, a runtime length): out = Mix(prev, in).
template <class T, int kN>
inline void MixRow(const T* __restrict prev, const T* __restrict in, T* __restrict out, int n,
                   T keep, T xi) {
  const int count = kN > 0 ? kN : n;
  for (int i = 0; i < count; ++i) out[i] = Mix(keep, prev[i], xi, in[i]);
}

namespace detail {
template <int K, class F, class G>
decltype(auto) DispatchFrom(int materials, F& f, G& other) {
  if constexpr (K > kMaxMaterials) {
    return other();
  } else {
    if (materials == K) return f(std::integral_constant<int, K>{});
    return DispatchFrom<K + 1>(materials, f, other);
  }
}
}  // namespace detail

// Calls f(std::integral_constant<int, K>) with K = materials when kMin <= materials <=
// kMaxMaterials, so that loops over the materials have a compile-time length; otherwise returns
// other() (a runtime-length kernel, or a throw; it must return what f returns).
template <int kMin = 1, class F, class G>
decltype(auto) DispatchMaterials(int materials, F&& f, G&& other) {
  return detail::DispatchFrom<kMin>(materials, f, other);
}

}  // namespace fusedep::nozzle_kernel
