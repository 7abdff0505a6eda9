// The mix in force per move and per equal-volume step of a mixed G-code file (file_mixes.h).
#include "paint/file_mixes.h"

#include <fmt/format.h>

#include <algorithm>

#include "paint/resample.h"
#include "util/error.h"

namespace fusedep {

bool FileMixes::AnyFlowChange() const {
  return std::any_of(flow.begin(), flow.end(), [](double f) { return f != 1.0; });
}

FileMixes ReadFileMixes(const Toolpath& path, const FileMixOptions& options) {
  FileMixes out;
  std::optional<GcodeFlavor> flavor = options.flavor;
  if (!flavor) flavor = DetectMixFlavor(path.text);
  out.flavor = flavor.value_or(options.fallback);
  MixInterpreter in({options.channels, out.flavor, options.rrf_tool});
  out.mixes.materials = options.channels;
  out.move.assign(path.moves.size(), -1);
  std::int64_t revision = -1;
  std::int32_t row = -1;
  std::size_t k = 0;
  for (std::int64_t i = 0; i < path.lines(); ++i) {
    in.Feed(path.Line(i), i + 1);
    for (; k < path.moves.size() && path.moves[k].line == i; ++k) {
      if (in.revision() != revision) {
        revision = in.revision();
        row = -1;
        if (in.HasMix()) {
          row = static_cast<std::int32_t>(out.flow.size());
          out.mixes.w.insert(out.mixes.w.end(), in.Mix().begin(), in.Mix().end());
          out.flow.push_back(in.Flow());
        }
      }
      if (path.moves[k].deposit > 0) in.CheckExtrusion(i + 1);
      out.move[k] = row;
    }
  }
  out.seen = in.seen();
  out.mix_lines = in.mix_lines();
  const unsigned sets = kMixM163 | kMixM164 | kMixM165 | kMixG1 | kMixM563 | kMixM567;
  if (!(out.seen & sets) && in.tools_selected() < 2)
    throw Error(
        "G-code: no mix commands (M163/M164, M165, G1 mixing factors, M567, or T-codes changing "
        "between tools): nothing says what the hotend mixes");
  return out;
}

Toolpath ScaleDeposits(const Toolpath& path, const FileMixes& mixes) {
  Toolpath scaled;
  scaled.moves = path.moves;
  scaled.layer_z = path.layer_z;
  scaled.relative_e = path.relative_e;
  for (std::size_t k = 0; k < scaled.moves.size(); ++k)
    if (mixes.move[k] >= 0)
      scaled.moves[k].deposit *= mixes.flow[static_cast<std::size_t>(mixes.move[k])];
  return scaled;
}

Mixtures StepMixes(const Toolpath& path, const std::vector<double>& cumulative, double step_volume,
                   std::int64_t steps, const FileMixes& mixes, std::span<const double> default_mix,
                   std::int64_t* steps_without_mix) {
  const auto n = static_cast<std::size_t>(mixes.mixes.materials);
  if (default_mix.size() != n)
    throw Error(
        fmt::format("score: a default mixture of {} for {} materials", default_mix.size(), n));
  const auto t_count = static_cast<std::size_t>(steps);
  Mixtures u(t_count, static_cast<int>(n));
  std::vector<double> volume(t_count, 0.0);
  std::vector<char> without(t_count, 0);
  ForEachPiece(path, cumulative, step_volume,
               [&](std::int64_t step, std::size_t k, double v0, double v1) {
                 const auto t = static_cast<std::size_t>(std::min(step, steps - 1));
                 const std::int32_t r = mixes.move[k];
                 const std::span<const double> mix =
                     r >= 0 ? mixes.mixes.row(static_cast<std::size_t>(r)) : default_mix;
                 const double dv = v1 - v0;
                 for (std::size_t i = 0; i < n; ++i) u.row(t)[i] += dv * mix[i];
                 volume[t] += dv;
                 without[t] |= r < 0;
               });
  for (std::size_t t = 0; t < t_count; ++t)
    for (std::size_t i = 0; i < n; ++i)
      u.row(t)[i] = volume[t] > 0 ? u.row(t)[i] / volume[t] : default_mix[i];
  if (steps_without_mix) *steps_without_mix = std::count(without.begin(), without.end(), 1);
  return u;
}

}  // namespace fusedep
