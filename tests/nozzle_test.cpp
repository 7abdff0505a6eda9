// Tests for the fusion-nozzle model: closed-form responses, the adjoint, streaming vs batch.
#include "print/nozzle.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "print/nozzle_kernel.h"
#include "util/error.h"

namespace fusedep {
namespace {

std::vector<double> RandomVector(std::size_t size, std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> v(size);
  for (double& x : v) x = normal(rng);
  return v;
}

// Random points on the simplex (normalised exponentials), `rows` of `n`.
std::vector<double> RandomSimplex(std::size_t rows, int n, std::mt19937_64& rng) {
  std::exponential_distribution<double> expo(1.0);
  std::vector<double> v(rows * n);
  for (std::size_t r = 0; r < rows; ++r) {
    double sum = 0;
    for (int i = 0; i < n; ++i) sum += v[r * n + i] = expo(rng);
    for (int i = 0; i < n; ++i) v[r * n + i] /= sum;
  }
  return v;
}

std::vector<double> Forward(const NozzleParams& p, int n, const std::vector<double>& u) {
  std::vector<double> m(u.size());
  NozzleForward<double>(p, n, u, m);
  return m;
}

std::vector<double> Adjoint(const NozzleParams& p, int n, const std::vector<double>& g) {
  std::vector<double> du(g.size());
  NozzleAdjoint<double>(p, n, g, du);
  return du;
}

double Dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

TEST(Nozzle, DefaultsAreThePapers) {
  NozzleParams p;
  EXPECT_EQ(p.xi, 0.6);  // paper, section III
  EXPECT_EQ(p.delay, 5);
  EXPECT_TRUE(p.default_mixture.empty());
  const std::vector<double> d = ResolvedDefaultMixture(p, 5);
  ASSERT_EQ(d.size(), 5u);
  for (double x : d) EXPECT_DOUBLE_EQ(x, 0.2);
}

// Default = material 0, command = material 1 from step 0 on: material 1's share is 0 while the
// delay lasts, then 1 - (1 - xi)^(t - n + 1).
TEST(Nozzle, StepResponseMatchesClosedForm) {
  for (double xi : {0.6, 0.25, 0.9, 1.0}) {
    for (int delay : {0, 1, 5, 12}) {
      NozzleParams p{xi, delay, {1, 0, 0}};
      const int n = 3, steps = 40;
      std::vector<double> u(steps * n, 0.0);
      for (int t = 0; t < steps; ++t) u[t * n + 1] = 1.0;
      const std::vector<double> m = Forward(p, n, u);
      for (int t = 0; t < steps; ++t) {
        const double expect = t < delay ? 0.0 : 1.0 - std::pow(1.0 - xi, t - delay + 1);
        EXPECT_NEAR(m[t * n + 1], expect, 1e-14) << "xi " << xi << " delay " << delay << " t " << t;
        EXPECT_NEAR(m[t * n + 0], 1.0 - expect, 1e-14);
        EXPECT_EQ(m[t * n + 2], 0.0);
      }
    }
  }
}

// The paper's nozzle (xi 0.6, n 5), checked against its explicit sum: M_t is the default
// weighted by (1 - xi)^(t - n + 1) plus sum_s xi (1 - xi)^(t - n - s) u_s.
TEST(Nozzle, MatchesExplicitSum) {
  std::mt19937_64 rng(7);
  const int n = 5, steps = 30;
  NozzleParams p;
  p.default_mixture = {0.1, 0.2, 0.3, 0.15, 0.25};
  const std::vector<double> u = RandomSimplex(steps, n, rng);
  const std::vector<double> m = Forward(p, n, u);
  for (int t = 0; t < steps; ++t) {
    for (int i = 0; i < n; ++i) {
      double expect = p.default_mixture[i] * std::pow(0.4, std::max(0, t - 5 + 1));
      for (int s = 0; s <= t - 5; ++s) expect += 0.6 * std::pow(0.4, t - 5 - s) * u[s * n + i];
      EXPECT_NEAR(m[t * n + i], expect, 1e-14);
    }
  }
}

TEST(Nozzle, NoMemoryNoDelayIsIdentity) {
  std::mt19937_64 rng(1);
  NozzleParams p{1.0, 0, {}};
  const int n = 5;
  const std::vector<double> u = RandomVector(17 * n, rng);  // any values, not only mixtures
  EXPECT_EQ(Forward(p, n, u), u);
  EXPECT_EQ(Adjoint(p, n, u), u);
}

// xi = 1 with a delay is a pure shift by n, the default filling the first n steps.
TEST(Nozzle, NoMemoryIsPureShift) {
  std::mt19937_64 rng(2);
  NozzleParams p{1.0, 3, {0.5, 0.5}};
  const int n = 2, steps = 9;
  const std::vector<double> u = RandomSimplex(steps, n, rng);
  const std::vector<double> m = Forward(p, n, u);
  for (int t = 0; t < steps; ++t)
    for (int i = 0; i < n; ++i) EXPECT_EQ(m[t * n + i], t < 3 ? 0.5 : u[(t - 3) * n + i]);
}

TEST(Nozzle, OutputStaysOnSimplex) {
  std::mt19937_64 rng(3);
  for (int n : {1, 3, 5, 11}) {
    NozzleParams p{0.37, 4, {}};
    p.default_mixture = RandomSimplex(1, n, rng);
    const std::vector<double> m = Forward(p, n, RandomSimplex(500, n, rng));
    for (std::size_t t = 0; t < 500; ++t) {
      double sum = 0;
      for (int i = 0; i < n; ++i) {
        EXPECT_GE(m[t * n + i], 0.0);
        sum += m[t * n + i];
      }
      EXPECT_NEAR(sum, 1.0, 1e-12);
    }
  }
}

// <A u, g> = <u, A^T g> with A the linear part: A u = F(u) - F(0), F the affine forward map.
TEST(Nozzle, AdjointPassesDotProductTest) {
  std::mt19937_64 rng(4);
  for (int n : {1, 3, 5, 9}) {
    for (int steps : {1, 4, 37, 600}) {
      for (int delay : {0, 1, 5, 40}) {
        for (double xi : {0.6, 0.05, 0.999, 1.0}) {
          NozzleParams p{xi, delay, {}};
          const std::vector<double> u = RandomVector(steps * n, rng);
          const std::vector<double> g = RandomVector(steps * n, rng);
          std::vector<double> au = Forward(p, n, u);
          const std::vector<double> offset = Forward(p, n, std::vector<double>(u.size(), 0.0));
          for (std::size_t k = 0; k < au.size(); ++k) au[k] -= offset[k];
          const double lhs = Dot(au, g);
          const double rhs = Dot(u, Adjoint(p, n, g));
          const double scale = std::sqrt(Dot(au, au) * Dot(g, g)) + 1e-300;
          EXPECT_LE(std::abs(lhs - rhs), 1e-10 * scale)
              << "n " << n << " steps " << steps << " delay " << delay << " xi " << xi;
        }
      }
    }
  }
}

// The adjoint against the transpose of the explicit matrix A[t][s] = xi (1 - xi)^(t - n - s).
TEST(Nozzle, AdjointMatchesExplicitTranspose) {
  std::mt19937_64 rng(5);
  const int n = 2, steps = 25, delay = 4;
  const double xi = 0.3;
  NozzleParams p{xi, delay, {}};
  const std::vector<double> g = RandomVector(steps * n, rng);
  const std::vector<double> du = Adjoint(p, n, g);
  for (int s = 0; s < steps; ++s) {
    for (int i = 0; i < n; ++i) {
      double expect = 0;
      for (int t = s + delay; t < steps; ++t)
        expect += xi * std::pow(1 - xi, t - delay - s) * g[t * n + i];
      EXPECT_NEAR(du[s * n + i], expect, 1e-13);
    }
  }
}

TEST(Nozzle, FloatAgreesWithDouble) {
  std::mt19937_64 rng(6);
  const int n = 5, steps = 300;
  NozzleParams p;
  const std::vector<double> u = RandomSimplex(steps, n, rng);
  const std::vector<double> m = Forward(p, n, u);
  const std::vector<double> du = Adjoint(p, n, u);
  std::vector<float> uf(u.begin(), u.end()), mf(u.size()), duf(u.size());
  NozzleForward<float>(p, n, uf, mf);
  NozzleAdjoint<float>(p, n, uf, duf);
  for (std::size_t k = 0; k < u.size(); ++k) {
    EXPECT_NEAR(mf[k], m[k], 1e-6);
    EXPECT_NEAR(duf[k], du[k], 1e-5);
  }
}

TEST(Nozzle, MixturesOverloads) {
  std::mt19937_64 rng(8);
  Mixtures u(20, 4);
  u.w = RandomSimplex(20, 4, rng);
  NozzleParams p;
  const Mixtures m = NozzleForward(p, u);
  EXPECT_EQ(m.materials, 4);
  EXPECT_EQ(m.w, Forward(p, 4, u.w));
  const Mixtures du = NozzleAdjoint(p, u);
  EXPECT_EQ(du.w, Adjoint(p, 4, u.w));
}

TEST(Nozzle, StreamingEqualsBatchBitForBit) {
  std::mt19937_64 rng(9);
  for (int n : {1, 3, 5, 8, 10}) {
    for (int delay : {0, 1, 5, 7}) {
      for (double xi : {0.6, 0.13, 1.0}) {
        NozzleParams p{xi, delay, {}};
        p.default_mixture = RandomSimplex(1, n, rng);
        const int steps = 123;
        const std::vector<double> u = RandomSimplex(steps, n, rng);
        const std::vector<double> batch = Forward(p, n, u);
        NozzleState state(p, n);
        std::vector<double> m(u.size());
        for (int round = 0; round < 2; ++round) {  // the second round checks Reset()
          state.Reset();
          for (int t = 0; t < steps; ++t) state.Step(u.data() + t * n, m.data() + t * n);
          EXPECT_EQ(std::memcmp(m.data(), batch.data(), m.size() * sizeof(double)), 0)
              << "n " << n << " delay " << delay << " xi " << xi;
          EXPECT_EQ(state.steps(), steps);
        }
      }
    }
  }
}

TEST(Nozzle, StreamingInPlaceAndPendingQueue) {
  std::mt19937_64 rng(10);
  const int n = 5, delay = 5, steps = 12;
  NozzleParams p;
  const std::vector<double> u = RandomSimplex(steps, n, rng);
  const std::vector<double> batch = Forward(p, n, u);
  NozzleState state(p, n);
  for (int k = 0; k < delay; ++k)
    for (int i = 0; i < n; ++i) EXPECT_EQ(state.Pending(k)[i], 0.2);
  for (int i = 0; i < n; ++i) EXPECT_EQ(state.chamber()[i], 0.2);
  std::vector<double> pending(delay * n);
  for (int t = 0; t < steps; ++t) {
    std::vector<double> buf(u.begin() + t * n, u.begin() + (t + 1) * n);
    state.Step(buf.data(), buf.data());  // u and m_out the same array
    for (int i = 0; i < n; ++i) {
      EXPECT_EQ(buf[i], batch[t * n + i]);
      EXPECT_EQ(state.chamber()[i], batch[t * n + i]);
    }
    // Pending(k) is the command issued at step t - delay + 1 + k (the default before step 0).
    state.CopyPending(pending.data());
    for (int k = 0; k < delay; ++k) {
      const int issued = t - delay + 1 + k;
      for (int i = 0; i < n; ++i) {
        const double expect = issued < 0 ? 0.2 : u[issued * n + i];
        EXPECT_EQ(state.Pending(k)[i], expect);
        EXPECT_EQ(pending[k * n + i], expect);
      }
    }
  }
  EXPECT_THROW(state.Pending(delay), Error);
  EXPECT_THROW(state.Pending(-1), Error);
}

void ExpectRejected(const NozzleParams& p, int materials, const std::string& needle) {
  try {
    Validate(p, materials);
    ADD_FAILURE() << "accepted, expected an error mentioning " << needle;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
  EXPECT_THROW((NozzleState(p, materials)), Error);
}

TEST(Nozzle, InvalidParamsRejectedNamingTheParameter) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  ExpectRejected({0.0, 5, {}}, 5, "xi");
  ExpectRejected({-0.1, 5, {}}, 5, "xi");
  ExpectRejected({1.0000001, 5, {}}, 5, "xi");
  ExpectRejected({nan, 5, {}}, 5, "xi");
  ExpectRejected({0.6, -1, {}}, 5, "delay");
  ExpectRejected({0.6, kMaxNozzleDelay + 1, {}}, 5, "delay");
  ExpectRejected({0.6, 5, {0.5, 0.5}}, 5, "default_mixture");
  ExpectRejected({0.6, 5, {1.2, -0.2, 0, 0, 0}}, 5, "default_mixture");
  ExpectRejected({0.6, 5, {nan, 0.5, 0.5, 0, 0}}, 5, "default_mixture");
  ExpectRejected({0.6, 5, {0.2, 0.2, 0.2, 0.2, 0.21}}, 5, "default_mixture");
  ExpectRejected({0.6, 5, {}}, 0, "materials");
  EXPECT_NO_THROW(Validate({1.0, 0, {0.2, 0.2, 0.2, 0.2, 0.2 + 5e-7}}, 5));
  EXPECT_NO_THROW(Validate({0.6, 5, {0, 0, 0, 0, 1}}, 5));
}

TEST(Nozzle, BadArraysRejected) {
  NozzleParams p;
  std::vector<double> u(10), m(9);
  EXPECT_THROW(NozzleForward<double>(p, 5, u, m), Error);  // size mismatch
  EXPECT_THROW(NozzleForward<double>(p, 3, u, u), Error);  // not a multiple of 3
  EXPECT_THROW(NozzleForward<double>(p, 5, u, u), Error);  // in place
  EXPECT_THROW(NozzleAdjoint<double>(p, 5, u, u), Error);  // in place
  EXPECT_THROW(NozzleForward<double>({0, 5, {}}, 5, u, u), Error);
  std::vector<double> empty_in, empty_out;
  EXPECT_NO_THROW(NozzleForward<double>(p, 5, empty_in, empty_out));
}

// The one step of print/nozzle_kernel.h and its variants: the two row forms agree bit for bit
// and with the scalar step to rounding (which of its two products the compiler fuses into an FMA
// depends on the loop around it, so the scalar step in another loop may differ in the last bit:
// the batch, streaming and environment recursions are compared bit for bit where they run, in
// StreamingEqualsBatchBitForBit and learn_env_test); the deadbeat inverts the step.
TEST(NozzleKernel, RowFormsAgreeAndTheDeadbeatInvertsTheStep) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    const double xi = 0.05 + 0.95 * uni(rng), keep = 1.0 - xi;
    double prev[5], in[5], row[5], place[5];
    for (int i = 0; i < 5; ++i) prev[i] = place[i] = uni(rng), in[i] = uni(rng);
    nozzle_kernel::MixRow<double, 5>(prev, in, row, 5, keep, xi);
    nozzle_kernel::MixInPlace(place, in, 5, keep, xi);
    for (int i = 0; i < 5; ++i) {
      EXPECT_EQ(std::memcmp(&row[i], &place[i], sizeof row[i]), 0);
      EXPECT_NEAR(row[i], keep * prev[i] + xi * in[i], 4e-16);
      // The deadbeat command deposits the target (to rounding).
      const double target = uni(rng);
      const double d = nozzle_kernel::Deadbeat(keep, prev[i], xi, target);
      EXPECT_NEAR(nozzle_kernel::Mix(keep, prev[i], xi, d), target, 1e-12);
    }
  }
}

TEST(NozzleKernel, AdjointStepIsNozzleAdjointsRecursion) {
  NozzleParams p;
  p.xi = 0.35;
  p.delay = 0;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  std::vector<double> g(40), du(40);
  for (double& v : g) v = uni(rng);
  NozzleAdjoint<double>(p, 1, g, du);
  // du_s = xi lambda_s with lambda_s = AdjointMix(keep, lambda_{s+1}, g_s), lambda_T = 0.
  const double keep = 1.0 - p.xi;
  double lambda = 0;
  for (int s = 39; s >= 0; --s) {
    lambda = nozzle_kernel::AdjointMix(keep, lambda, g[s]);
    EXPECT_EQ(du[s], p.xi * lambda) << s;
  }
}

}  // namespace
}  // namespace fusedep
