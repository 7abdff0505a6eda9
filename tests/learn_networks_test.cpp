// Tests for the networks: Gaussian log-density and entropy against closed forms and sampling,
// the fast actor kernel against the LibTorch forward pass, and batch independence of the kernel.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <numbers>
#include <random>

#include "learn/kernel.h"
#include "learn/networks.h"
#include "learn/rng.h"

namespace fusedep::learn {
namespace {

TEST(LearnDistribution, LogProbMatchesTheClosedFormDensity) {
  torch::manual_seed(3);
  const auto mean = torch::randn({7, 4}, torch::kFloat64);
  const auto log_std = torch::randn({4}, torch::kFloat64) * 0.5;
  const auto action = torch::randn({7, 4}, torch::kFloat64) * 2;
  const auto lp = GaussianLogProb(mean, log_std, action);
  ASSERT_EQ(lp.sizes(), (std::vector<std::int64_t>{7}));
  for (int b = 0; b < 7; ++b) {
    double expected = 0;
    for (int i = 0; i < 4; ++i) {
      const double s = std::exp(log_std[i].item<double>());
      const double d = action[b][i].item<double>() - mean[b][i].item<double>();
      expected += std::log(std::exp(-d * d / (2 * s * s)) / (s * std::sqrt(2 * std::numbers::pi)));
    }
    EXPECT_NEAR(lp[b].item<double>(), expected, 1e-12);
  }
}

TEST(LearnDistribution, EntropyMatchesTheClosedFormAndSampling) {
  const std::vector<double> ls = {-1.0, 0.0, 0.7};
  const auto log_std = torch::tensor(ls, torch::kFloat64);
  double closed = 0;
  for (double l : ls)
    closed += 0.5 * std::log(2 * std::numbers::pi * std::numbers::e * std::exp(2 * l));
  EXPECT_NEAR(GaussianEntropy(log_std).item<double>(), closed, 1e-12);
  // Monte Carlo: H = E[-log p(a)] under samples from the distribution (the trainer's sampler).
  Rng rng(11);
  const int count = 200000;
  std::vector<double> a(static_cast<std::size_t>(count) * 3);
  double sum[3] = {}, sq[3] = {};
  for (int k = 0; k < count; ++k)
    for (int i = 0; i < 3; ++i) {
      const double z = rng.Normal();
      a[k * 3 + i] = 0.25 + std::exp(ls[i]) * z;
      sum[i] += z;
      sq[i] += z * z;
    }
  for (int i = 0; i < 3; ++i) {  // the sampler is standard normal
    EXPECT_NEAR(sum[i] / count, 0.0, 0.01);
    EXPECT_NEAR(sq[i] / count, 1.0, 0.01);
  }
  const auto actions = torch::from_blob(a.data(), {count, 3}, torch::kFloat64);
  const auto mean = torch::full({count, 3}, 0.25, torch::kFloat64);
  const double mc = -GaussianLogProb(mean, log_std, actions).mean().item<double>();
  // Standard error of -log p is about sqrt(3/2)/sqrt(count) = 0.0027.
  EXPECT_NEAR(mc, closed, 0.015);
}

struct KernelCase {
  Activation activation;
  bool nozzle_state;
  bool observe_inverse;
  int window = 15;
  int delay = 5;
  std::vector<int> channels = {32, 64, 128};
  int hidden = 512;
};

class LearnKernel : public ::testing::TestWithParam<KernelCase> {};

TEST_P(LearnKernel, MatchesTheLibTorchForwardPass) {
  const KernelCase c = GetParam();
  ObservationSpec obs;
  obs.materials = 5;
  obs.window = c.window;
  obs.delay = c.delay;
  obs.nozzle_state = c.nozzle_state;
  obs.observe_inverse = c.observe_inverse;
  NetworkSpec net;
  net.activation = c.activation;
  net.channels = c.channels;
  net.hidden = c.hidden;
  torch::manual_seed(5);
  ActorCritic model(obs, net, -1.0, 1.0, 1.0);
  {  // Non-trivial LayerNorm affine parameters, so the kernel's permutation of them is tested.
    torch::NoGradGuard guard;
    for (auto& p : model->actor->named_parameters(true))
      if (p.key().rfind("ln", 0) == 0) p.value().add_(0.1 * torch::randn_like(p.value()));
  }
  const ActorKernel kernel(obs, net, model->ExportActor());
  const int batch = 37;
  const int wsize = obs.WindowChannels() * obs.window, xsize = std::max(1, obs.ExtraSize());
  auto w = torch::rand({batch, obs.WindowChannels(), obs.window});
  auto x = torch::rand({batch, xsize});
  torch::Tensor expected;
  {
    torch::NoGradGuard guard;
    expected = model->actor->forward(w, x).contiguous();
  }
  std::vector<float> mean(static_cast<std::size_t>(batch) * 5);
  kernel.Forward(w.data_ptr<float>(), obs.ExtraSize() ? x.data_ptr<float>() : nullptr, batch,
                 mean.data(), 2);
  double max_err = 0, max_abs = 0;
  for (int i = 0; i < batch * 5; ++i) {
    max_err =
        std::max(max_err, std::fabs(static_cast<double>(mean[i]) - expected.data_ptr<float>()[i]));
    max_abs = std::max(max_abs, std::fabs(static_cast<double>(expected.data_ptr<float>()[i])));
  }
  EXPECT_GT(max_abs, 1e-3);  // the outputs are not trivially zero
  EXPECT_LT(max_err, 2e-4 * std::max(1.0, max_abs));
  // Batch independence: every sample alone, or in another batch split, gives the same bits.
  for (int b = 0; b < batch; b += 9) {
    float one[5];
    kernel.Forward(w.data_ptr<float>() + b * wsize,
                   obs.ExtraSize() ? x.data_ptr<float>() + b * xsize : nullptr, 1, one, 1);
    for (int i = 0; i < 5; ++i) EXPECT_EQ(one[i], mean[b * 5 + i]) << "sample " << b;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Activations, LearnKernel,
    ::testing::Values(KernelCase{Activation::kRelu, true, true},
                      KernelCase{Activation::kRelu, false, false},
                      KernelCase{Activation::kSiren, true, false},
                      KernelCase{Activation::kPaper, true, true},
                      KernelCase{Activation::kRelu, true, true, 5, 0, {8, 8, 8}, 32}));

TEST(LearnNetworks, ZeroHeadGainGivesAZeroMeanAndTheConfiguredSpread) {
  ObservationSpec obs;
  obs.materials = 4;
  obs.window = 6;
  obs.delay = 2;
  NetworkSpec net;
  net.channels = {4, 4, 4};
  net.hidden = 8;
  ActorCritic model(obs, net, -2.5, 0.0, 1.0);
  torch::NoGradGuard guard;
  const auto out = model->actor->forward(torch::rand({3, obs.WindowChannels(), 6}),
                                         torch::rand({3, obs.ExtraSize()}));
  EXPECT_EQ(out.abs().max().item<float>(), 0.0f);
  EXPECT_FLOAT_EQ(model->log_std[0].item<float>(), -2.5f);
}

}  // namespace
}  // namespace fusedep::learn
