// The fusion-nozzle model: validation, batch forward and adjoint passes, and the streaming state.
#include "print/nozzle.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <type_traits>
#include <utility>

#include "print/nozzle_kernel.h"
#include "util/error.h"

namespace fusedep {
namespace {

// Tolerance on the sum of a user-given default mixture.
constexpr double kSumTolerance = 1e-6;

using nozzle_kernel::AdjointMix;
using nozzle_kernel::MixRow;

// The batch kernels with a compile-time number of materials for 1 to kMaxMaterials, a runtime
// length (kN = 0) otherwise. Batch and streaming code both go through here, so they run the same
// kernel.
template <class F>
decltype(auto) DispatchMaterials(int materials, F&& f) {
  return nozzle_kernel::DispatchMaterials(materials, f,
                                          [&] { return f(std::integral_constant<int, 0>{}); });
}

template <class T, int kN>
void ForwardKernel(int n, std::int64_t steps, int delay, T keep, T xi, const T* def, const T* u,
                   T* m) {
  const std::int64_t lead = std::min<std::int64_t>(delay, steps);
  const T* prev = def;
  // Steps before the first command arrives mix in the default mixture.
  for (std::int64_t t = 0; t < lead; ++t) {
    T* out = m + t * n;
    MixRow<T, kN>(prev, def, out, n, keep, xi);
    prev = out;
  }
  for (std::int64_t t = lead; t < steps; ++t) {
    T* out = m + t * n;
    MixRow<T, kN>(prev, u + (t - delay) * n, out, n, keep, xi);
    prev = out;
  }
}

template <class T, int kN>
void AdjointKernel(int n, std::int64_t steps, int delay, T keep, T xi, const T* g, T* du) {
  // lambda_t = g_t + keep * lambda_{t+1}: the sensitivity of L to M_t through all later steps.
  std::conditional_t<(kN > 0), std::array<T, (kN > 0 ? kN : 1)>, std::vector<T>> lambda{};
  if constexpr (kN == 0) lambda.assign(static_cast<std::size_t>(n), T(0));
  const int count = kN > 0 ? kN : n;
  // Commands issued in the last `delay` steps never reach the deposit.
  const std::int64_t tail = std::max<std::int64_t>(0, steps - delay);
  std::fill(du + tail * n, du + steps * n, T(0));
  for (std::int64_t t = steps - 1; t >= 0; --t) {
    const T* gt = g + t * n;
    for (int i = 0; i < count; ++i) lambda[i] = AdjointMix(keep, lambda[i], gt[i]);
    if (t >= delay) {
      T* out = du + (t - delay) * n;
      for (int i = 0; i < count; ++i) out[i] = xi * lambda[i];
    }
  }
}

template <class T>
bool Overlap(std::span<const T> a, std::span<const T> b) {
  if (a.empty() || b.empty()) return false;
  std::less<const T*> less;
  return less(a.data(), b.data() + b.size()) && less(b.data(), a.data() + a.size());
}

template <class T>
void CheckSequence(const char* what, int materials, std::size_t in_size, std::size_t out_size) {
  if (in_size % static_cast<std::size_t>(materials) != 0)
    throw Error(fmt::format("{}: input has {} values, not a multiple of {} materials", what,
                            in_size, materials));
  if (out_size != in_size)
    throw Error(fmt::format("{}: output has {} values, input has {}", what, out_size, in_size));
}

}  // namespace

void Validate(const NozzleParams& params, int materials) {
  if (materials < 1)
    throw Error(fmt::format("nozzle: number of materials must be at least 1, got {}", materials));
  if (!(params.xi > 0.0 && params.xi <= 1.0))  // also rejects NaN
    throw Error(fmt::format("nozzle xi (mixing ratio) must be in (0, 1], got {}", params.xi));
  if (params.delay < 0)
    throw Error(fmt::format("nozzle delay must be >= 0 steps, got {}", params.delay));
  if (params.delay > kMaxNozzleDelay)
    throw Error(fmt::format("nozzle delay must be at most {} steps, got {}", kMaxNozzleDelay,
                            params.delay));
  const auto& d = params.default_mixture;
  if (d.empty()) return;
  if (d.size() != static_cast<std::size_t>(materials))
    throw Error(fmt::format("nozzle default_mixture has {} entries, expected one per material ({})",
                            d.size(), materials));
  double sum = 0.0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    if (!std::isfinite(d[i]) || d[i] < 0.0)
      throw Error(
          fmt::format("nozzle default_mixture[{}] must be finite and >= 0, got {}", i, d[i]));
    sum += d[i];
  }
  if (std::abs(sum - 1.0) > kSumTolerance)
    throw Error(fmt::format("nozzle default_mixture must sum to 1 (within {}), sums to {}",
                            kSumTolerance, sum));
}

std::vector<double> ResolvedDefaultMixture(const NozzleParams& params, int materials) {
  Validate(params, materials);
  if (!params.default_mixture.empty()) return params.default_mixture;
  return std::vector<double>(static_cast<std::size_t>(materials), 1.0 / materials);
}

template <class T>
void NozzleForward(const NozzleParams& params, int materials, std::span<const T> u,
                   std::span<T> m) {
  const std::vector<double> def64 = ResolvedDefaultMixture(params, materials);
  CheckSequence<T>("nozzle forward", materials, u.size(), m.size());
  if (Overlap<T>(u, m)) throw Error("nozzle forward: input and output arrays overlap");
  const std::vector<T> def(def64.begin(), def64.end());
  const auto steps = static_cast<std::int64_t>(u.size() / static_cast<std::size_t>(materials));
  const T keep = static_cast<T>(1.0 - params.xi);
  const T xi = static_cast<T>(params.xi);
  DispatchMaterials(materials, [&](auto k) {
    ForwardKernel<T, decltype(k)::value>(materials, steps, params.delay, keep, xi, def.data(),
                                         u.data(), m.data());
  });
}

template <class T>
void NozzleAdjoint(const NozzleParams& params, int materials, std::span<const T> g,
                   std::span<T> du) {
  Validate(params, materials);
  CheckSequence<T>("nozzle adjoint", materials, g.size(), du.size());
  if (Overlap<T>(g, du)) throw Error("nozzle adjoint: input and output arrays overlap");
  const auto steps = static_cast<std::int64_t>(g.size() / static_cast<std::size_t>(materials));
  const T keep = static_cast<T>(1.0 - params.xi);
  const T xi = static_cast<T>(params.xi);
  DispatchMaterials(materials, [&](auto k) {
    AdjointKernel<T, decltype(k)::value>(materials, steps, params.delay, keep, xi, g.data(),
                                         du.data());
  });
}

template void NozzleForward<float>(const NozzleParams&, int, std::span<const float>,
                                   std::span<float>);
template void NozzleForward<double>(const NozzleParams&, int, std::span<const double>,
                                    std::span<double>);
template void NozzleAdjoint<float>(const NozzleParams&, int, std::span<const float>,
                                   std::span<float>);
template void NozzleAdjoint<double>(const NozzleParams&, int, std::span<const double>,
                                    std::span<double>);

Mixtures NozzleForward(const NozzleParams& params, const Mixtures& u) {
  Mixtures m(u.rows(), u.materials);
  NozzleForward<double>(params, u.materials, u.w, m.w);
  return m;
}

Mixtures NozzleAdjoint(const NozzleParams& params, const Mixtures& g) {
  Mixtures du(g.rows(), g.materials);
  NozzleAdjoint<double>(params, g.materials, g.w, du.w);
  return du;
}

NozzleState::NozzleState(const NozzleParams& params, int materials)
    : materials_(materials),
      delay_(params.delay),
      xi_(params.xi),
      keep_(1.0 - params.xi),
      default_(ResolvedDefaultMixture(params, materials)),
      chamber_(static_cast<std::size_t>(materials)),
      scratch_(static_cast<std::size_t>(materials)),
      ring_(static_cast<std::size_t>(params.delay) * static_cast<std::size_t>(materials)) {
  Reset();
}

void NozzleState::Reset() {
  steps_ = 0;
  head_ = 0;
  std::copy(default_.begin(), default_.end(), chamber_.begin());
  for (int k = 0; k < delay_; ++k)
    std::copy(default_.begin(), default_.end(), ring_.begin() + std::ptrdiff_t{k} * materials_);
}

void NozzleState::Step(const double* u, double* m_out) {
  const int n = materials_;
  // The command mixed in now: the one issued `delay` steps ago, or u itself without delay.
  double* slot = delay_ > 0 ? ring_.data() + std::ptrdiff_t{head_} * n : nullptr;
  const double* src = delay_ > 0 ? slot : u;
  // MixRow's arguments are declared non-aliasing, so the previous chamber goes via scratch.
  double* prev = scratch_.data();
  std::copy(chamber_.begin(), chamber_.end(), prev);
  DispatchMaterials(n, [&](auto k) {
    MixRow<double, decltype(k)::value>(prev, src, chamber_.data(), n, keep_, xi_);
  });
  if (delay_ > 0) {
    std::copy(u, u + n, slot);  // the new command joins the queue in the freed slot
    head_ = head_ + 1 == delay_ ? 0 : head_ + 1;
  }
  std::copy(chamber_.begin(), chamber_.end(), m_out);
  ++steps_;
}

std::span<const double> NozzleState::Pending(int k) const {
  if (k < 0 || k >= delay_)
    throw Error(fmt::format("nozzle state: pending command {} out of range [0, {})", k, delay_));
  int row = head_ + k;
  if (row >= delay_) row -= delay_;
  return {ring_.data() + std::ptrdiff_t{row} * materials_, static_cast<std::size_t>(materials_)};
}

void NozzleState::CopyPending(double* out) const {
  const std::size_t n = static_cast<std::size_t>(materials_);
  for (int k = 0; k < delay_; ++k) {
    int row = head_ + k;
    if (row >= delay_) row -= delay_;
    std::copy_n(ring_.data() + static_cast<std::size_t>(row) * n, n, out + k * n);
  }
}

}  // namespace fusedep
