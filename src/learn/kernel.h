// The policy network's parameters as plain arrays, and a fast batched forward pass of the actor
// without LibTorch (the RLtools model: a few tight, vectorised loops, no per-op dispatch).
//
// The network (DESIGN.md, "Networks"): three 1x3 convolutions (padding 1, so the window keeps
// its length), flatten, concatenate the nozzle-state vector, one hidden fully connected layer,
// a linear head. Activation after every hidden layer:
//   relu   max(x, 0)
//   siren  sin(30 x)                       (Sitzmann et al. 2020, omega_0 = 30)
//   paper  sin(pi/6 * LayerNorm(x))        (the paper's section V: LayerNorm, then a sine whose
//                                           amplitude maps the normalised range, about +-3,
//                                           onto the monotone interval [-pi/2, pi/2])
// LayerNorm normalises all features of a layer of one sample (C x L for a convolution), with
// learned per-feature scale and shift, epsilon 1e-5 (the LibTorch default).
//
// Determinism. Every output of the fast forward pass is computed by the same sequence of
// floating-point operations whatever the batch size, the sample's position in the batch or the
// number of threads, so a policy run in segments reproduces a sequential run bit for bit.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "learn/config.h"

namespace fusedep::learn {

struct TensorData {
  std::string name;
  std::vector<std::int64_t> shape;
  std::vector<float> values;
};

struct TensorShape {
  std::string name;
  std::vector<std::int64_t> shape;
};

// Names (as LibTorch's named_parameters() gives them) and shapes of one network's parameters,
// in registration order. `log_std` adds the actor's state-independent log standard deviation.
std::vector<TensorShape> NetShapes(const ObservationSpec& obs, const NetworkSpec& net, int outputs,
                                   bool log_std);

// sin(pi/6 x): the paper activation's sine after LayerNorm.
inline constexpr double kPaperSineScale = 0.52359877559829887;  // pi / 6
// SIREN's omega_0 (Sitzmann et al., "Implicit Neural Representations with Periodic
// Activation Functions", 2020).
inline constexpr double kSirenOmega = 30.0;
inline constexpr double kLayerNormEps = 1e-5;  // torch::nn::LayerNorm's default

class ActorKernel {
 public:
  // `tensors` must match NetShapes(obs, net, obs.materials, true) (names and shapes), or
  // Error is thrown.
  ActorKernel(const ObservationSpec& obs, const NetworkSpec& net,
              const std::vector<TensorData>& tensors);

  int outputs() const { return outputs_; }
  // The action means for `batch` observations: window (batch x C x L, as BatchEnv writes it)
  // and extra (batch x X); mean: batch x outputs. Uses up to `threads` threads.
  void Forward(const float* window, const float* extra, int batch, float* mean,
               int threads = 1) const;

 private:
  struct Dense {  // y = W x + b with W stored transposed: in x out, row per input
    int in = 0, out = 0;
    std::vector<float> wt, bias;
    std::vector<float> ln_scale, ln_shift;  // LayerNorm after it (paper activation), permuted
  };
  void ForwardRange(const float* window, const float* extra, int begin, int end, float* mean) const;

  ObservationSpec obs_;
  NetworkSpec net_;
  int outputs_ = 0;
  int window_ = 0;
  int c0_ = 0;
  int extra_ = 0;
  Dense conv_[3];
  Dense fc_;
  Dense head_;
};

}  // namespace fusedep::learn
