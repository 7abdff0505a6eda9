// Fast actor forward pass: convolutions as small GEMMs over a zero-padded [position][channel]
// buffer, register-tiled fused multiply-adds in a fixed order, a vectorisable sine.
#include "learn/kernel.h"

#include <fmt/format.h>
#include <omp.h>

#include <algorithm>
#include <cmath>

#include "util/error.h"

namespace fusedep::learn {
namespace {

// Samples per block: the unit of work of a thread (through all layers, with its own scratch).
constexpr int kBlock = 16;

// y[r][h] = bias[h] + sum_k x[r][k] * wt[k][h], for S rows and HB outputs starting at h0. Each
// output is the bias followed by fused multiply-adds in ascending k: the same operations for
// every tile shape, which is what makes results independent of batching.
template <int S, int HB>
inline void GemmTile(const float* x, std::size_t xs, int d, const float* wt, int out, int h0,
                     const float* bias, float* y, std::size_t ys) {
  float acc[S][HB];
  for (int s = 0; s < S; ++s)
    for (int h = 0; h < HB; ++h) acc[s][h] = bias[h0 + h];
  for (int k = 0; k < d; ++k) {
    const float* w = wt + static_cast<std::size_t>(k) * out + h0;
    for (int s = 0; s < S; ++s) {
      const float xv = x[s * xs + k];
#pragma omp simd
      for (int h = 0; h < HB; ++h) acc[s][h] = std::fma(xv, w[h], acc[s][h]);
    }
  }
  for (int s = 0; s < S; ++s)
    for (int h = 0; h < HB; ++h) y[s * ys + h0 + h] = acc[s][h];
}

template <int HB>
inline void GemmColumns(const float* x, std::size_t xs, int rows, int d, const float* wt, int out,
                        int h0, const float* bias, float* y, std::size_t ys) {
  int r = 0;
  for (; r + 4 <= rows; r += 4)
    GemmTile<4, HB>(x + r * xs, xs, d, wt, out, h0, bias, y + r * ys, ys);
  for (; r < rows; ++r) GemmTile<1, HB>(x + r * xs, xs, d, wt, out, h0, bias, y + r * ys, ys);
}

void Gemm(const float* x, std::size_t xs, int rows, int d, const float* wt, int out,
          const float* bias, float* y, std::size_t ys) {
  int h0 = 0;
  for (; h0 + 64 <= out; h0 += 64) GemmColumns<64>(x, xs, rows, d, wt, out, h0, bias, y, ys);
  for (; h0 + 16 <= out; h0 += 16) GemmColumns<16>(x, xs, rows, d, wt, out, h0, bias, y, ys);
  for (; h0 < out; ++h0) GemmColumns<1>(x, xs, rows, d, wt, out, h0, bias, y, ys);
}

// sin(x) to a few float ulps for |x| < 2^16: reduction by pi (Cody-Waite, two parts; the high
// part has 8 significant bits, so k * hi is exact) and an odd Taylor polynomial of degree 13 on
// [-pi/2, pi/2] (truncation error below 1e-9). Branch-free, so loops over it vectorise.
inline float FastSin(float x) {
  constexpr float kInvPi = 0.318309886183790672f;
  constexpr float kPiHi = 3.140625f;
  constexpr float kPiLo = 9.67653589793e-4f;
  const float k = std::floor(x * kInvPi + 0.5f);
  float r = x - k * kPiHi;
  r = r - k * kPiLo;
  const float r2 = r * r;
  float p = 1.0f / 6227020800.0f;
  p = p * r2 - 1.0f / 39916800.0f;
  p = p * r2 + 1.0f / 362880.0f;
  p = p * r2 - 1.0f / 5040.0f;
  p = p * r2 + 1.0f / 120.0f;
  p = p * r2 - 1.0f / 6.0f;
  p = p * r2 + 1.0f;
  const float odd = static_cast<float>(static_cast<int>(k) & 1);
  return (1.0f - 2.0f * odd) * (r * p);
}

void Activate(Activation act, float* v, int count, const float* ln_scale, const float* ln_shift) {
  switch (act) {
    case Activation::kRelu:
#pragma omp simd
      for (int i = 0; i < count; ++i) v[i] = std::max(v[i], 0.0f);
      break;
    case Activation::kSiren: {
      const float omega = static_cast<float>(kSirenOmega);
#pragma omp simd
      for (int i = 0; i < count; ++i) v[i] = FastSin(omega * v[i]);
      break;
    }
    case Activation::kPaper: {
      double sum = 0;
      for (int i = 0; i < count; ++i) sum += v[i];
      const double mean = sum / count;
      double sq = 0;
      for (int i = 0; i < count; ++i) sq += (v[i] - mean) * (v[i] - mean);
      const float inv = static_cast<float>(1.0 / std::sqrt(sq / count + kLayerNormEps));
      const float m = static_cast<float>(mean);
      const float scale = static_cast<float>(kPaperSineScale);
#pragma omp simd
      for (int i = 0; i < count; ++i)
        v[i] = FastSin(scale * ((v[i] - m) * inv * ln_scale[i] + ln_shift[i]));
      break;
    }
  }
}

const TensorData& Find(const std::vector<TensorData>& tensors, const TensorShape& want) {
  for (const auto& t : tensors) {
    if (t.name != want.name) continue;
    if (t.shape != want.shape)
      throw Error(
          fmt::format("parameter {} has the wrong shape for the policy's network", want.name));
    std::int64_t count = 1;
    for (auto s : t.shape) count *= s;
    if (static_cast<std::int64_t>(t.values.size()) != count)
      throw Error(fmt::format("parameter {} has {} values, its shape needs {}", want.name,
                              t.values.size(), count));
    return t;
  }
  throw Error(fmt::format("policy parameters lack {}", want.name));
}

}  // namespace

std::vector<TensorShape> NetShapes(const ObservationSpec& obs, const NetworkSpec& net, int outputs,
                                   bool log_std) {
  std::vector<TensorShape> s;
  const std::int64_t L = obs.window;
  std::int64_t in = obs.WindowChannels();
  const bool ln = net.activation == Activation::kPaper;
  for (int k = 0; k < 3; ++k) {
    const std::int64_t c = net.channels.at(k);
    s.push_back({fmt::format("conv{}.weight", k), {c, in, 3}});
    s.push_back({fmt::format("conv{}.bias", k), {c}});
    if (ln) {
      s.push_back({fmt::format("ln{}.weight", k), {c, L}});
      s.push_back({fmt::format("ln{}.bias", k), {c, L}});
    }
    in = c;
  }
  const std::int64_t h = net.hidden;
  s.push_back({"fc.weight", {h, in * L + obs.ExtraSize()}});
  s.push_back({"fc.bias", {h}});
  if (ln) {
    s.push_back({"ln_fc.weight", {h}});
    s.push_back({"ln_fc.bias", {h}});
  }
  s.push_back({"head.weight", {outputs, h}});
  s.push_back({"head.bias", {outputs}});
  if (log_std) s.push_back({"log_std", {outputs}});
  return s;
}

ActorKernel::ActorKernel(const ObservationSpec& obs, const NetworkSpec& net,
                         const std::vector<TensorData>& tensors)
    : obs_(obs), net_(net) {
  outputs_ = obs.materials;
  window_ = obs.window;
  c0_ = obs.WindowChannels();
  extra_ = obs.ExtraSize();
  const auto shapes = NetShapes(obs, net, outputs_, true);
  auto get = [&](const std::string& name) -> const TensorData& {
    for (const auto& s : shapes)
      if (s.name == name) return Find(tensors, s);
    throw Error("internal: unknown parameter " + name);
  };
  const bool ln = net.activation == Activation::kPaper;
  const int L = window_;
  int in = c0_;
  for (int k = 0; k < 3; ++k) {
    const int c = net.channels[k];
    Dense& d = conv_[k];
    d.in = 3 * in;
    d.out = c;
    const auto& w = get(fmt::format("conv{}.weight", k)).values;  // [c][in][3]
    d.wt.resize(static_cast<std::size_t>(d.in) * c);
    for (int o = 0; o < c; ++o)
      for (int i = 0; i < in; ++i)
        for (int t = 0; t < 3; ++t)
          d.wt[(static_cast<std::size_t>(t) * in + i) * c + o] = w[(o * in + i) * 3 + t];
    d.bias = get(fmt::format("conv{}.bias", k)).values;
    if (ln) {  // [c][L] -> [L][c]
      const auto& g = get(fmt::format("ln{}.weight", k)).values;
      const auto& b = get(fmt::format("ln{}.bias", k)).values;
      d.ln_scale.resize(g.size());
      d.ln_shift.resize(b.size());
      for (int o = 0; o < c; ++o)
        for (int l = 0; l < L; ++l) {
          d.ln_scale[l * c + o] = g[o * L + l];
          d.ln_shift[l * c + o] = b[o * L + l];
        }
    }
    in = c;
  }
  // Fully connected: torch flattens [c][L] as c * L + l; the kernel's buffer is [L][c].
  const int c3 = in, h = net.hidden;
  fc_.in = c3 * L + extra_;
  fc_.out = h;
  const auto& w = get("fc.weight").values;  // [h][c3 * L + X]
  fc_.wt.resize(static_cast<std::size_t>(fc_.in) * h);
  for (int o = 0; o < h; ++o) {
    const float* row = w.data() + static_cast<std::size_t>(o) * fc_.in;
    for (int c = 0; c < c3; ++c)
      for (int l = 0; l < L; ++l)
        fc_.wt[(static_cast<std::size_t>(l) * c3 + c) * h + o] = row[c * L + l];
    for (int x = 0; x < extra_; ++x)
      fc_.wt[(static_cast<std::size_t>(c3) * L + x) * h + o] = row[c3 * L + x];
  }
  fc_.bias = get("fc.bias").values;
  if (ln) {
    fc_.ln_scale = get("ln_fc.weight").values;
    fc_.ln_shift = get("ln_fc.bias").values;
  }
  head_.in = h;
  head_.out = outputs_;
  const auto& hw = get("head.weight").values;  // [out][h]
  head_.wt.resize(static_cast<std::size_t>(h) * outputs_);
  for (int o = 0; o < outputs_; ++o)
    for (int i = 0; i < h; ++i)
      head_.wt[static_cast<std::size_t>(i) * outputs_ + o] = hw[o * h + i];
  head_.bias = get("head.bias").values;
}

void ActorKernel::Forward(const float* window, const float* extra, int batch, float* mean,
                          int threads) const {
  const int blocks = (batch + kBlock - 1) / kBlock;
  if (threads <= 1 || blocks <= 1) {
    for (int b = 0; b < blocks; ++b)
      ForwardRange(window, extra, b * kBlock, std::min(batch, (b + 1) * kBlock), mean);
    return;
  }
#pragma omp parallel for num_threads(threads) schedule(static)
  for (int b = 0; b < blocks; ++b)
    ForwardRange(window, extra, b * kBlock, std::min(batch, (b + 1) * kBlock), mean);
}

void ActorKernel::ForwardRange(const float* window, const float* extra, int begin, int end,
                               float* mean) const {
  const int L = window_;
  const int c1 = conv_[0].out, c2 = conv_[1].out, c3 = conv_[2].out;
  const int d = fc_.in, h = fc_.out;
  // Per-thread scratch, grown once.
  thread_local std::vector<float> pad0, pad1, pad2, fc_in, hidden;
  auto grow = [](std::vector<float>& v, std::size_t n) {
    if (v.size() < n) v.assign(n, 0.0f);
  };
  grow(pad0, static_cast<std::size_t>(L + 2) * c0_);
  grow(pad1, static_cast<std::size_t>(L + 2) * c1);
  grow(pad2, static_cast<std::size_t>(L + 2) * c2);
  grow(fc_in, static_cast<std::size_t>(kBlock) * d);
  grow(hidden, static_cast<std::size_t>(kBlock) * h);
  // Zero padding rows (position -1 and L).
  std::fill(pad0.begin(), pad0.begin() + c0_, 0.0f);
  std::fill(pad0.begin() + (L + 1) * c0_, pad0.begin() + (L + 2) * c0_, 0.0f);
  std::fill(pad1.begin(), pad1.begin() + c1, 0.0f);
  std::fill(pad1.begin() + (L + 1) * c1, pad1.begin() + (L + 2) * c1, 0.0f);
  std::fill(pad2.begin(), pad2.begin() + c2, 0.0f);
  std::fill(pad2.begin() + (L + 1) * c2, pad2.begin() + (L + 2) * c2, 0.0f);
  const Activation act = net_.activation;
  const int rows = end - begin;
  for (int r = 0; r < rows; ++r) {
    const int sample = begin + r;
    const float* w = window + static_cast<std::size_t>(sample) * c0_ * L;  // [c0][L]
    for (int c = 0; c < c0_; ++c)
      for (int l = 0; l < L; ++l) pad0[(l + 1) * c0_ + c] = w[c * L + l];
    // Convolution k reads the padded rows l, l+1, l+2 (positions l-1, l, l+1) as one
    // contiguous input of 3 * channels.
    Gemm(pad0.data(), c0_, L, conv_[0].in, conv_[0].wt.data(), c1, conv_[0].bias.data(),
         pad1.data() + c1, c1);
    Activate(act, pad1.data() + c1, L * c1, conv_[0].ln_scale.data(), conv_[0].ln_shift.data());
    Gemm(pad1.data(), c1, L, conv_[1].in, conv_[1].wt.data(), c2, conv_[1].bias.data(),
         pad2.data() + c2, c2);
    Activate(act, pad2.data() + c2, L * c2, conv_[1].ln_scale.data(), conv_[1].ln_shift.data());
    float* x = fc_in.data() + static_cast<std::size_t>(r) * d;
    Gemm(pad2.data(), c2, L, conv_[2].in, conv_[2].wt.data(), c3, conv_[2].bias.data(), x, c3);
    Activate(act, x, L * c3, conv_[2].ln_scale.data(), conv_[2].ln_shift.data());
    if (extra_ > 0)
      std::copy(extra + static_cast<std::size_t>(sample) * extra_,
                extra + static_cast<std::size_t>(sample + 1) * extra_, x + L * c3);
  }
  Gemm(fc_in.data(), d, rows, d, fc_.wt.data(), h, fc_.bias.data(), hidden.data(), h);
  for (int r = 0; r < rows; ++r)
    Activate(act, hidden.data() + static_cast<std::size_t>(r) * h, h, fc_.ln_scale.data(),
             fc_.ln_shift.data());
  Gemm(hidden.data(), h, rows, h, head_.wt.data(), outputs_, head_.bias.data(),
       mean + static_cast<std::size_t>(begin) * outputs_, outputs_);
}

}  // namespace fusedep::learn
