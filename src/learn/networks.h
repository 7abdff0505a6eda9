// The actor and critic networks in LibTorch (for training), their initialisation, and the
// Gaussian action distribution. Internal to the learn layer: the only header here that includes
// LibTorch; the policy file and the fast forward pass (kernel.h) are torch-free.
//
// Action distribution. A diagonal Gaussian with a state-dependent mean (the actor's head) and a
// state-independent learned log standard deviation, over an unbounded action a in R^N; the
// environment maps a onto the simplex (softmax, or the projected residual, ActionMode), so the
// log-probability and the entropy are those of the Gaussian on a:
//   log p(a) = sum_i [ -(a_i - mu_i)^2 / (2 sigma_i^2) - log sigma_i - log(2 pi) / 2 ]
//   H        = sum_i [ log sigma_i + (1 + log(2 pi)) / 2 ]
// The deterministic action for evaluation is the mean.
#pragma once
#include <torch/torch.h>

#include <string>
#include <vector>

#include "learn/config.h"
#include "learn/kernel.h"

namespace fusedep::learn {

// One network: three 1x3 convolutions, flatten, concatenate `extra`, a hidden layer, a head.
class NetImpl : public torch::nn::Module {
 public:
  NetImpl(const ObservationSpec& obs, const NetworkSpec& net, int outputs, double head_gain);
  // window: [B, C, L]; extra: [B, X] (ignored when X = 0). Returns [B, outputs].
  torch::Tensor forward(const torch::Tensor& window, const torch::Tensor& extra);

 private:
  torch::Tensor Act(const torch::Tensor& x, torch::nn::LayerNorm& ln);
  Activation activation_;
  int extra_ = 0;
  torch::nn::Conv1d conv0_{nullptr}, conv1_{nullptr}, conv2_{nullptr};
  torch::nn::LayerNorm ln0_{nullptr}, ln1_{nullptr}, ln2_{nullptr}, ln_fc_{nullptr};
  torch::nn::Linear fc_{nullptr}, head_{nullptr};
};
TORCH_MODULE(Net);

// Actor (mean and log_std) and critic, registered as "actor", "critic" and "log_std".
class ActorCriticImpl : public torch::nn::Module {
 public:
  ActorCriticImpl(const ObservationSpec& obs, const NetworkSpec& net, double init_log_std,
                  double actor_head_gain, double critic_head_gain);
  Net actor{nullptr}, critic{nullptr};
  torch::Tensor log_std;
  // The actor's parameters as plain arrays (NetShapes names; log_std included).
  std::vector<TensorData> ExportActor();
  // Sets the actor's parameters (and log_std) from arrays ExportActor wrote; throws Error if a
  // name or shape does not match.
  void ImportActor(const std::vector<TensorData>& tensors);
};
TORCH_MODULE(ActorCritic);

// The parameters of `module` (named with `prefix`) and the optimiser's state, as the bytes of
// a LibTorch archive: what a training checkpoint holds of the networks.
std::string SaveTrainingState(torch::nn::Module& module, const std::string& prefix,
                              torch::optim::Optimizer& optimizer);
// Restores what SaveTrainingState wrote into the same kind of module and optimiser; throws Error
// starting with `origin` for unreadable bytes or parameters of another shape.
void LoadTrainingState(const std::string& bytes, torch::nn::Module& module,
                       const std::string& prefix, torch::optim::Optimizer& optimizer,
                       const std::string& origin);

// Gaussian log-density of `action` [B, A] under mean [B, A] and log_std [A]: [B].
torch::Tensor GaussianLogProb(const torch::Tensor& mean, const torch::Tensor& log_std,
                              const torch::Tensor& action);
// Entropy of that Gaussian (independent of the mean): a scalar.
torch::Tensor GaussianEntropy(const torch::Tensor& log_std);

}  // namespace fusedep::learn
