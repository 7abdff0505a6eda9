// Colour sources: gradients and projected images (color_source.h).
#include "paint/color_source.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "color/color_space.h"
#include "image/image.h"
#include "paint/mesh_source.h"
#include "util/error.h"

namespace fusedep {

namespace {

using Vec = std::array<double, 3>;

std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  while (true) {
    const auto p = s.find(sep, start);
    parts.push_back(s.substr(start, p - start));
    if (p == std::string::npos) break;
    start = p + 1;
  }
  return parts;
}

Vec ParseHex(std::string c, const std::string& spec) {
  if (!c.empty() && c[0] == '#') c.erase(0, 1);
  Vec rgb{};
  if (c.size() != 6 || c.find_first_not_of("0123456789abcdefABCDEF") != std::string::npos)
    throw Error(fmt::format("--color {}: '{}' is not a colour (#rrggbb)", spec, c));
  for (int i = 0; i < 3; ++i)
    rgb[i] = color::SrgbToLinear(std::stoi(c.substr(2 * i, 2), nullptr, 16) / 255.0);
  return rgb;
}

double Dot(const Vec& a, const Vec& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

class Gradient : public ColorSource {
 public:
  Gradient(Vec dir, std::vector<Vec> colors, const Box& box)
      : dir_(dir), colors_(std::move(colors)) {
    lo_ = 1e300;
    double hi = -1e300;
    for (int corner = 0; corner < 8; ++corner) {
      const Vec p{corner & 1 ? box.hi[0] : box.lo[0], corner & 2 ? box.hi[1] : box.lo[1],
                  corner & 4 ? box.hi[2] : box.lo[2]};
      lo_ = std::min(lo_, Dot(p, dir_));
      hi = std::max(hi, Dot(p, dir_));
    }
    span_ = std::max(hi - lo_, 1e-9);
  }
  Vec At(const Vec& p) const override {
    const double s = std::clamp((Dot(p, dir_) - lo_) / span_, 0.0, 1.0) *
                     static_cast<double>(colors_.size() - 1);
    const auto k = std::min(static_cast<std::size_t>(s), colors_.size() - 2);
    const double f = s - static_cast<double>(k);
    Vec c{};
    for (int i = 0; i < 3; ++i) c[i] = (1 - f) * colors_[k][i] + f * colors_[k + 1][i];
    return c;
  }
  Vec View() const override {
    // A gradient along Z is best seen from the front; another from across its direction.
    return std::abs(dir_[1]) > 0.9 ? Vec{-1, 0, 0} : Vec{0, -1, 0};
  }

 private:
  Vec dir_;
  std::vector<Vec> colors_;
  double lo_ = 0, span_ = 1;
};

class Projected : public ColorSource {
 public:
  Projected(const Image& image, std::string view, const Box& box)
      : view_(std::move(view)), box_(box), w_(image.width), h_(image.height) {
    linear_.resize(image.rgb.size());
    for (std::size_t i = 0; i < image.rgb.size(); ++i)
      linear_[i] = static_cast<float>(color::SrgbToLinear(image.rgb[i] / 255.0));
  }
  Vec At(const Vec& p) const override {
    double u = 0, v = 0;  // image coordinates in [0, 1]: right, down
    auto rel = [&](int axis) {
      return (p[axis] - box_.lo[axis]) / std::max(box_.hi[axis] - box_.lo[axis], 1e-9);
    };
    if (view_ == "cylinder") {
      const double dx = p[0] - 0.5 * (box_.lo[0] + box_.hi[0]);
      const double dy = p[1] - 0.5 * (box_.lo[1] + box_.hi[1]);
      u = 0.5 + std::atan2(dx, -dy) / (2 * std::numbers::pi);
      v = 1 - rel(2);
    } else if (view_ == "-y") {
      u = rel(0), v = 1 - rel(2);
    } else if (view_ == "+y") {
      u = 1 - rel(0), v = 1 - rel(2);
    } else if (view_ == "-x") {
      u = 1 - rel(1), v = 1 - rel(2);
    } else if (view_ == "+x") {
      u = rel(1), v = 1 - rel(2);
    } else if (view_ == "+z") {
      u = rel(0), v = 1 - rel(1);
    } else {  // -z
      u = 1 - rel(0), v = 1 - rel(1);
    }
    return Sample(u, v);
  }
  Vec View() const override {
    if (view_ == "+y") return {0, 1, 0};
    if (view_ == "-x") return {-1, 0, 0};
    if (view_ == "+x") return {1, 0, 0};
    if (view_ == "+z") return {0, 0, 1};
    if (view_ == "-z") return {0, 0, -1};
    return {0, -1, 0};
  }

 private:
  Vec Sample(double u, double v) const {
    const double x = std::clamp(u * w_ - 0.5, 0.0, w_ - 1.0);
    const double y = std::clamp(v * h_ - 0.5, 0.0, h_ - 1.0);
    const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
    const int x1 = std::min(x0 + 1, w_ - 1), y1 = std::min(y0 + 1, h_ - 1);
    const double fx = x - x0, fy = y - y0;
    Vec c{};
    for (int i = 0; i < 3; ++i) {
      auto at = [&](int xx, int yy) {
        return linear_[(static_cast<std::size_t>(yy) * w_ + xx) * 3 + i];
      };
      c[i] = (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x1, y0)) +
             fy * ((1 - fx) * at(x0, y1) + fx * at(x1, y1));
    }
    return c;
  }
  std::string view_;
  Box box_;
  int w_ = 0, h_ = 0;
  std::vector<float> linear_;
};

// Colour by tool: a colour per tool, the same everywhere.
class ByTool : public ColorSource {
 public:
  explicit ByTool(std::vector<Vec> colors) : colors_(std::move(colors)) {}
  Vec At(const Vec& p) const override { return AtTool(p, 0); }
  Vec AtTool(const Vec&, int tool) const override {
    return colors_[static_cast<std::size_t>(std::clamp<int>(tool, 0, colors_.size() - 1))];
  }
  Vec View() const override { return {0, -1, 0}; }

 private:
  std::vector<Vec> colors_;
};

std::unique_ptr<ColorSource> MakeToolSource(const std::string& rest, const std::string& spec,
                                            const ToolContext& tools) {
  std::vector<std::string> given = tools.slicer_colors;
  const bool from_option = !rest.empty();
  if (from_option) given = Split(rest, ',');
  std::vector<Vec> colors;
  int highest = 0;
  for (int t = 0; t < 32; ++t)
    if (tools.tools_used >> t & 1u) highest = t;
  for (int t = 0; t <= highest; ++t) {
    const bool used = tools.tools_used >> t & 1u;
    const std::string c = static_cast<std::size_t>(t) < given.size() ? given[t] : "";
    if (c.empty() && used)
      throw Error(fmt::format(
          "--color {}: no colour for tool T{} ({}); give one per tool: tool:#rrggbb,#rrggbb,...",
          spec, t,
          from_option ? fmt::format("{} given", given.size())
                      : (given.empty() ? std::string("the G-code names no tool colours")
                                       : fmt::format("the G-code names {}", given.size()))));
    colors.push_back(c.empty() ? Vec{1, 1, 1} : ParseHex(c, spec));
  }
  return std::make_unique<ByTool>(std::move(colors));
}

}  // namespace

bool IsColorSourceSpec(const std::string& spec) {
  for (const char* kind : {"gradient:", "image:", "mesh:", "tool:"})
    if (spec.rfind(kind, 0) == 0) return true;
  return spec == "tool";
}

std::unique_ptr<ColorSource> MakeColorSource(const std::string& spec, const Box& box,
                                             const ToolContext& tools) {
  const auto colon = spec.find(':');
  const std::string kind = spec.substr(0, colon);
  const std::string rest = colon == std::string::npos ? "" : spec.substr(colon + 1);
  if (kind == "gradient") {
    const auto c2 = rest.find(':');
    if (c2 == std::string::npos)
      throw Error(
          fmt::format("--color {}: expected gradient:z:C1,C2 or gradient:DX,DY,DZ:C1,C2", spec));
    const std::string axis = rest.substr(0, c2);
    Vec dir{0, 0, 1};
    if (axis != "z") {
      const auto parts = Split(axis, ',');
      if (parts.size() != 3)
        throw Error(fmt::format("--color {}: direction '{}' must be z or DX,DY,DZ", spec, axis));
      for (int i = 0; i < 3; ++i) {
        try {
          std::size_t used = 0;
          dir[i] = std::stod(parts[i], &used);
          if (used != parts[i].size() || !std::isfinite(dir[i])) throw std::invalid_argument("");
        } catch (const std::exception&) {
          throw Error(fmt::format("--color {}: direction '{}' is not three numbers", spec, axis));
        }
      }
      // Scaled by its largest component first: the squares of 1e200 overflow to infinity (and
      // those of 1e-200 vanish), which made every direction's unit vector zero or NaN.
      const double largest = std::max({std::abs(dir[0]), std::abs(dir[1]), std::abs(dir[2])});
      if (!(largest > 0)) throw Error(fmt::format("--color {}: the direction is zero", spec));
      for (double& d : dir) d /= largest;
      const double len = std::sqrt(Dot(dir, dir));
      for (double& d : dir) d /= len;
    }
    std::vector<Vec> colors;
    for (const std::string& c : Split(rest.substr(c2 + 1), ','))
      colors.push_back(ParseHex(c, spec));
    if (colors.size() < 2)
      throw Error(fmt::format("--color {}: a gradient needs at least two colours", spec));
    return std::make_unique<Gradient>(dir, std::move(colors), box);
  }
  if (kind == "image") {
    std::string file = rest, view = "-y";
    const auto last = rest.rfind(':');
    if (last != std::string::npos) {
      const std::string tail = rest.substr(last + 1);
      for (const char* v : {"-y", "+y", "-x", "+x", "+z", "-z", "cylinder"})
        if (tail == v) {
          view = tail;
          file = rest.substr(0, last);
        }
    }
    if (file.empty()) throw Error(fmt::format("--color {}: no image file given", spec));
    return std::make_unique<Projected>(LoadImage(file), view, box);
  }
  if (kind == "mesh") return MakeMeshSource(rest, box, spec);
  if (kind == "tool") return MakeToolSource(rest, spec, tools);
  throw Error(
      fmt::format("--color {}: unknown colour source '{}' (valid: gradient:z:C1,C2, "
                  "gradient:DX,DY,DZ:C1,C2, image:FILE[:-y|+y|-x|+x|+z|-z|cylinder], "
                  "mesh:FILE.obj[:DX,DY,DZ], tool[:C0,C1,..])",
                  spec, kind));
}

}  // namespace fusedep
