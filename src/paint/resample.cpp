// Equal-volume resampling of a toolpath (resample.h).
#include "paint/resample.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "paint/nozzle_units.h"
#include "util/error.h"

namespace fusedep {

namespace {
constexpr std::size_t kColorBlock = 1 << 14;  // pieces whose colours are looked up together
}  // namespace

std::vector<double> CumulativeVolume(const Toolpath& path, double filament_area) {
  std::vector<double> c(path.moves.size() + 1, 0.0);
  for (std::size_t k = 0; k < path.moves.size(); ++k)
    c[k + 1] = c[k] + std::max(path.moves[k].deposit, 0.0) * filament_area;
  return c;
}

void ForEachPiece(const Toolpath& path, const std::vector<double>& cumulative, double step_volume,
                  const std::function<void(std::int64_t, std::size_t, double, double)>& fn) {
  for (std::size_t k = 0; k < path.moves.size(); ++k) {
    const double a = cumulative[k], b = cumulative[k + 1];
    if (!(b > a)) continue;
    auto step = static_cast<std::int64_t>(std::floor(a / step_volume));
    double v = a;
    while (v < b) {
      const double end = std::min(b, static_cast<double>(step + 1) * step_volume);
      if (end > v) fn(step, k, v, end);
      v = end;
      ++step;
    }
  }
}

std::array<double, 3> PointAt(const ToolpathMove& m, double v0, double v1, double v) {
  // The unretraction part of E (e - deposit) comes first along the move, then the deposit.
  const double repaid = m.e > 0 ? (m.e - m.deposit) / m.e : 0.0;
  const double f = v1 > v0 ? repaid + (1 - repaid) * (v - v0) / (v1 - v0) : 1.0;
  return {m.from[0] + f * (m.to[0] - m.from[0]), m.from[1] + f * (m.to[1] - m.from[1]),
          m.from[2] + f * (m.to[2] - m.from[2])};
}

Box ObjectBox(const Toolpath& path) { return FindObjectFrames(path).Plate(); }

PaintSteps Resample(const Toolpath& path, double filament_area, double step_volume,
                    const Visibility& visibility, const ColorSource& source,
                    const FractionFn& progress) {
  const ObjectFrames frames = FindObjectFrames(path);
  MoveColors colors{&frames, std::vector<const ColorSource*>(frames.frames.size(), &source)};
  return Resample(path, filament_area, step_volume, visibility, colors, progress);
}

PaintSteps Resample(const Toolpath& path, double filament_area, double step_volume,
                    const Visibility& visibility, const MoveColors& colors,
                    const FractionFn& progress) {
  if (!colors.frames || colors.sources.size() != colors.frames->frames.size() ||
      colors.frames->of_move.size() != path.moves.size())
    throw Error("paint: the colour sources do not match the object frames");
  PaintSteps s;
  s.step_volume = step_volume;
  s.box = colors.frames->Plate();
  s.cumulative = CumulativeVolume(path, filament_area);
  const double total = s.cumulative.back();
  s.count = CheckedStepCount(total, step_volume, "paint",
                             "use a larger --step-volume (it is rounded to a whole fraction of "
                             "the nozzle's dead volume, so a nozzle with a tiny dead volume "
                             "needs a dead volume of 0 or a larger one)");
  const auto t_count = static_cast<std::size_t>(s.count);
  s.weight.assign(t_count, 0.0f);
  s.linear_rgb.assign(t_count * 3, 0.0f);
  s.point.assign(t_count * 3, 0.0f);
  s.layer.assign(t_count, -1);
  std::vector<double> volume(t_count, 0.0), color_weight(t_count, 0.0), best(t_count, -1.0);
  std::vector<double> rgb(t_count * 3, 0.0);
  // Pieces are gathered in blocks whose colours are looked up in parallel (a mesh's lookups are
  // the costly part), then added to their steps in file order, so that the result does not
  // depend on the number of threads.
  struct Piece {
    std::size_t step, move;
    double v0, v1, w;
    std::array<double, 3> mid, color;
  };
  std::vector<Piece> block;
  block.reserve(kColorBlock);
  auto flush = [&] {
    const auto n = static_cast<std::ptrdiff_t>(block.size());
#pragma omp parallel for schedule(dynamic, 256)
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      Piece& q = block[static_cast<std::size_t>(i)];
      const ToolpathMove& m = path.moves[q.move];
      const ColorSource& source =
          *colors.sources[static_cast<std::size_t>(colors.frames->of_move[q.move])];
      q.color = q.w > 0 ? source.AtTool(q.mid, m.tool) : source.AtHidden(q.mid, m.tool);
    }
    for (const Piece& q : block) {
      const std::size_t t = q.step;
      const double dv = q.v1 - q.v0, cw = dv * (q.w + 1e-3);
      for (int i = 0; i < 3; ++i) rgb[t * 3 + i] += cw * q.color[i];
      color_weight[t] += cw;
      volume[t] += dv;
      s.weight[t] += static_cast<float>(q.w * dv);
      if (cw > best[t]) {
        best[t] = cw;
        for (int i = 0; i < 3; ++i) s.point[t * 3 + i] = static_cast<float>(q.mid[i]);
        s.layer[t] = path.moves[q.move].layer;
      }
    }
    block.clear();
  };
  const double moves = static_cast<double>(std::max<std::size_t>(path.moves.size(), 1));
  std::size_t reported = 0;
  ForEachPiece(path, s.cumulative, step_volume,
               [&](std::int64_t step, std::size_t k, double v0, double v1) {
                 if (progress && k >= reported + 0x4000) {
                   reported = k;
                   progress(static_cast<double>(k) / moves);
                 }
                 const ToolpathMove& m = path.moves[k];
                 block.push_back({static_cast<std::size_t>(std::min(step, s.count - 1)),
                                  k,
                                  v0,
                                  v1,
                                  visibility[m.feature],
                                  PointAt(m, s.cumulative[k], s.cumulative[k + 1], 0.5 * (v0 + v1)),
                                  {}});
                 if (block.size() == kColorBlock) flush();
               });
  flush();
  for (std::size_t t = 0; t < t_count; ++t) {
    if (volume[t] > 0) s.weight[t] = static_cast<float>(s.weight[t] / volume[t]);
    for (int i = 0; i < 3; ++i)
      s.linear_rgb[t * 3 + i] =
          color_weight[t] > 0 ? static_cast<float>(rgb[t * 3 + i] / color_weight[t]) : 0.0f;
  }
  if (progress) progress(1.0);
  return s;
}

}  // namespace fusedep
