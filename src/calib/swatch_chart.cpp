#include "calib/swatch_chart.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "calib/color_fit.h"
#include "color/kubelka_munk.h"
#include "eval/figures.h"
#include "print/mix_command.h"
#include "util/error.h"

namespace fusedep {

namespace {

constexpr int kTopLayers = kSwatchTopLayers;

std::string Mm(double v) { return fmt::format("{:.3f}", v); }
std::string Filament(double v) { return fmt::format("{:.6f}", v); }

// Writes the chart section: one swatch after the other, as swatch_chart.h states.
class ChartWriter {
 public:
  ChartWriter(const SwatchChart& chart, const PrinterDescription& printer, GcodeFlavor flavor)
      : c_(chart), p_(printer), dialect_(MixDialectOf(printer, flavor)) {
    e_per_mm_ = chart.line_width * chart.layer_height / printer.FilamentArea();
    safe_z_ = printer.origin[2] + (chart.layers - 1) * chart.layer_height + printer.travel_lift;
  }

  std::string& out() { return out_; }

  void Swatch(const ChartSwatch& s) {
    units_ = RoundMix(s.fractions, p_.mix_decimals);
    out_ += fmt::format("; swatch {}: {}\n", s.number, fmt::join(s.fractions, " "));
    const int lines = static_cast<int>(std::lround(s.size / c_.line_width));
    const double half = 0.5 * c_.line_width;
    for (int layer = 0; layer < c_.layers; ++layer) {
      const double z = p_.origin[2] + layer * c_.layer_height;
      const bool along_x = layer % 2 == 0 || layer == c_.layers - 1;
      // Line j's centre across the fill, and its two ends along it.
      auto across = [&](int j) { return (along_x ? s.y : s.x) + half + j * c_.line_width; };
      const double lo = (along_x ? s.x : s.y) + half, hi = (along_x ? s.x : s.y) + s.size - half;
      auto point = [&](double along, double acr) {
        return along_x ? std::pair{along, acr} : std::pair{acr, along};
      };
      const auto [sx, sy] = point(lo, across(0));
      if (layer == 0) {
        Travel(sx, sy, z);
        AppendMixCommand(out_, dialect_, units_);
      } else {
        out_ += fmt::format("G0 X{} Y{} Z{} F{}\n", Mm(sx), Mm(sy), Mm(z), Speed(p_.travel_speed));
        out_ += fmt::format("G1 F{}\n", Speed(p_.print_speed));
      }
      for (int j = 0; j < lines; ++j) {
        const double end = j % 2 == 0 ? hi : lo;
        const auto [ex, ey] = point(end, across(j));
        Extrude(ex, ey, hi - lo);
        if (j + 1 < lines) {
          const auto [nx, ny] = point(end, across(j + 1));
          Extrude(nx, ny, c_.line_width);
        }
      }
    }
  }

 private:
  static std::string Speed(double mm_per_s) { return Mm(mm_per_s * 60.0); }

  void Travel(double x, double y, double z) {
    out_ += fmt::format("G0 Z{} F{}\n", Mm(safe_z_), Speed(p_.travel_speed));
    out_ += fmt::format("G0 X{} Y{} F{}\n", Mm(x), Mm(y), Speed(p_.travel_speed));
    out_ += fmt::format("G0 Z{} F{}\n", Mm(z), Speed(p_.travel_speed));
    out_ += fmt::format("G1 F{}\n", Speed(p_.print_speed));
  }

  void Extrude(double x, double y, double length) {
    out_ += fmt::format("G1 X{} Y{} E{}", Mm(x), Mm(y), Filament(length * e_per_mm_));
    if (dialect_.OnMove()) AppendMixWords(out_, dialect_, units_);
    out_ += '\n';
  }

  const SwatchChart& c_;
  const PrinterDescription& p_;
  MixDialect dialect_;
  std::vector<std::int64_t> units_;
  double e_per_mm_ = 0, safe_z_ = 0;
  std::string out_;
};

}  // namespace

void CheckSwatchChartOptions(const SwatchChartOptions& o) {
  if (!(o.size >= kMinSwatchSize && o.size <= kMaxSwatchSize))
    throw Error(fmt::format("swatch size {} mm is outside [{}, {}]", o.size, kMinSwatchSize,
                            kMaxSwatchSize));
  if (!(o.gap >= 0 && o.gap <= kMaxSwatchGap))
    throw Error(fmt::format("swatch gap {} mm is outside [0, {}]", o.gap, kMaxSwatchGap));
  if (o.layers < kTopLayers + 1 || o.layers > kMaxSwatchLayers)
    throw Error(fmt::format("swatch layers {} is outside [{}, {}]", o.layers, kTopLayers + 1,
                            kMaxSwatchLayers));
  if (o.columns < 0 || o.columns > kMaxSwatchColumns)
    throw Error(
        fmt::format("columns {} is outside [0 (automatic), {}]", o.columns, kMaxSwatchColumns));
  if (o.levels != 0 && (o.levels < 2 || o.levels > kMaxChartLevels))
    throw Error(fmt::format("mixing levels {} is outside [2, {}] (or 0: automatic)", o.levels,
                            kMaxChartLevels));
  if (!std::isfinite(o.mixing_volume) || !std::isfinite(o.dead_volume))
    throw Error("the nozzle's volumes must be finite");
}

int ChartSwatchCount(int n, bool triples, int levels) {
  return n + n * (n - 1) / 2 * (levels - 1) + (triples ? n * (n - 1) * (n - 2) / 6 : 0);
}

bool ChartDetermined(int count, int n, int folds) {
  const int largest_fold = (count + folds - 1) / folds;
  return count - largest_fold >= ColorFitParameters(n);
}

int AutoLevels(int n, bool triples) {
  constexpr int kLevels[] = {4, 5, 8, 10, 16, 20};  // 1/L is an exact decimal for each
  for (int levels : kLevels)
    if (ChartDetermined(ChartSwatchCount(n, triples, levels), n, kDefaultColorFolds)) return levels;
  return kLevels[std::size(kLevels) - 1];
}

std::vector<std::vector<double>> ChartMixtures(int n, bool triples, int levels) {
  if (n < 2 || n > kMaxMaterials)
    throw Error(fmt::format("a swatch chart needs 2 to {} materials, not {}", kMaxMaterials, n));
  if (levels < 2 || levels > kMaxChartLevels)
    throw Error(fmt::format("mixing levels {} is outside [2, {}]", levels, kMaxChartLevels));
  std::vector<std::vector<double>> out;
  for (int i = 0; i < n; ++i) {
    out.emplace_back(n, 0.0);
    out.back()[i] = 1.0;
  }
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j)
      for (int k = levels - 1; k >= 1; --k) {  // i's share from (L-1)/L down to 1/L
        out.emplace_back(n, 0.0);
        out.back()[i] = static_cast<double>(k) / levels;
        out.back()[j] = static_cast<double>(levels - k) / levels;
      }
  if (triples)
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j)
        for (int k = j + 1; k < n; ++k) {
          out.emplace_back(n, 0.0);
          out.back()[i] = out.back()[j] = out.back()[k] = 1.0 / 3.0;
        }
  return out;
}

SwatchChart LayOutSwatchChart(const Materials& materials, const PrinterDescription& printer,
                              const SwatchChartOptions& options) {
  CheckSwatchChartOptions(options);
  SwatchChart chart;
  chart.levels =
      options.levels > 0 ? options.levels : AutoLevels(materials.size(), options.triples);
  const std::vector<std::vector<double>> mixtures =
      ChartMixtures(materials.size(), options.triples, chart.levels);
  chart.materials = materials.Names();
  chart.line_width = printer.line_width;
  chart.layer_height = printer.layer_height;
  chart.layers = options.layers;
  chart.gap = options.gap;
  chart.size = std::max(1.0, std::round(options.size / printer.line_width)) * printer.line_width;
  const int count = static_cast<int>(mixtures.size());
  chart.columns = options.columns > 0 ? std::min(options.columns, count)
                                      : static_cast<int>(std::ceil(std::sqrt(double(count))));
  chart.rows = (count + chart.columns - 1) / chart.columns;
  const double pitch = chart.size + chart.gap;
  chart.width = chart.columns * pitch - chart.gap;
  chart.depth = chart.rows * pitch - chart.gap;
  for (int k = 0; k < count; ++k) {
    ChartSwatch s;
    s.number = k + 1;
    s.fractions = mixtures[k];
    s.row = k / chart.columns;
    s.column = k % chart.columns;
    s.size = chart.size;
    s.x = printer.origin[0] + s.column * pitch;
    s.y = printer.origin[1] + (chart.rows - 1 - s.row) * pitch;
    chart.swatches.push_back(std::move(s));
  }
  const double x_end = printer.origin[0] + chart.width, y_end = printer.origin[1] + chart.depth;
  if (printer.bed_size && (printer.origin[0] < 0 || printer.origin[1] < 0 ||
                           x_end > (*printer.bed_size)[0] || y_end > (*printer.bed_size)[1]))
    throw Error(fmt::format(
        "the swatch chart ({} swatches, {:.1f} x {:.1f} mm from the origin X{} Y{}) does not fit "
        "the {} x {} mm bed; use smaller squares (--size), a smaller --gap or other --columns",
        count, chart.width, chart.depth, printer.origin[0], printer.origin[1],
        (*printer.bed_size)[0], (*printer.bed_size)[1]));
  chart.below_top_volume =
      (chart.layers - kTopLayers) * chart.size * chart.size * chart.layer_height;
  if (options.mixing_volume > 0) {
    chart.flush_volume = options.dead_volume + std::log(1000.0) * options.mixing_volume;
    if (chart.flush_volume > chart.below_top_volume)
      throw Error(fmt::format(
          "a swatch's layers below its top {} ({:.1f} mm^3) do not flush the nozzle of the "
          "previous mix ({:.1f} mm^3 for 99.9 %: dead volume + ln(1000) x mixing volume); use "
          "more --layers or bigger squares (--size)",
          kTopLayers, chart.below_top_volume, chart.flush_volume));
  }
  return chart;
}

std::string SwatchChartGcode(const SwatchChart& chart, const PrinterDescription& printer,
                             GcodeFlavor flavor) {
  if (flavor == GcodeFlavor::kMarlin &&
      static_cast<int>(chart.materials.size()) > kMaxMarlinChannels)
    throw Error(fmt::format("Marlin mixes at most {} channels; the chart has {} materials",
                            kMaxMarlinChannels, chart.materials.size()));
  ChartWriter w(chart, printer, flavor);
  std::string& out = w.out();
  out += fmt::format("; fusedep swatch chart: {} swatches of {:.1f} mm, {} layers of {} mm\n",
                     chart.swatches.size(), chart.size, chart.layers, chart.layer_height);
  out += "; numbers as in layout.json: 1 at the back left, left to right, then to the front\n";
  for (std::size_t i = 0; i < chart.materials.size(); ++i)
    out += flavor == GcodeFlavor::kMarlin
               ? fmt::format("; channel {}: {}\n", kMarlinMixLetters[i], chart.materials[i])
               : fmt::format("; drive {} of tool {}: {}\n", i + 1, printer.rrf_tool,
                             chart.materials[i]);
  out += "; --- start_gcode ---\n";
  const std::string& start = printer.start_gcode.For(flavor);
  out += start + (start.empty() || start.back() == '\n' ? "" : "\n");
  out +=
      "; --- image: swatch chart ---\nG21 ; millimetres\nG90 ; absolute positions\n"
      "M83 ; relative extrusion\n";
  if (flavor == GcodeFlavor::kRrf) out += fmt::format("T{} ; the mixing tool\n", printer.rrf_tool);
  for (const ChartSwatch& s : chart.swatches) w.Swatch(s);
  out += fmt::format("G0 Z{:.3f} F{:.3f}\n",
                     printer.origin[2] + chart.layers * chart.layer_height + printer.travel_lift,
                     printer.travel_speed * 60.0);
  out += "; --- end_gcode ---\n";
  const std::string& end = printer.end_gcode.For(flavor);
  out += end + (end.empty() || end.back() == '\n' ? "" : "\n");
  return out;
}

nlohmann::json SwatchLayoutJson(const SwatchChart& chart) {
  using nlohmann::json;
  json swatches = json::array();
  for (const ChartSwatch& s : chart.swatches) {
    json fractions = json::object();
    for (std::size_t i = 0; i < chart.materials.size(); ++i)
      fractions[chart.materials[i]] = s.fractions[i];
    swatches.push_back({{"number", s.number},
                        {"row", s.row},
                        {"column", s.column},
                        {"x", s.x},
                        {"y", s.y},
                        {"center", {s.x + 0.5 * s.size, s.y + 0.5 * s.size}},
                        {"size", s.size},
                        {"fractions", std::move(fractions)}});
  }
  return {{"materials", chart.materials},
          {"columns", chart.columns},
          {"rows", chart.rows},
          {"width_mm", chart.width},
          {"depth_mm", chart.depth},
          {"size_mm", chart.size},
          {"gap_mm", chart.gap},
          {"layers", chart.layers},
          {"levels", chart.levels},
          {"layer_height_mm", chart.layer_height},
          {"flush_volume_mm3", chart.flush_volume},
          {"volume_below_top_mm3", chart.below_top_volume},
          {"numbering",
           "1 at the back left seen from above, left to right, then to the front; "
           "x, y: the square's front-left corner on the bed (mm)"},
          {"swatches", std::move(swatches)}};
}

Image SwatchChartPreview(const SwatchChart& chart, const Materials& materials, int px_per_mm) {
  if (px_per_mm < 1 || px_per_mm > 20) throw Error("preview scale must be 1 to 20 px per mm");
  const KubelkaMunk km(materials);
  const int margin = 6 * px_per_mm, band = 10 * px_per_mm;
  Image img;
  img.width = static_cast<int>(std::ceil(chart.width * px_per_mm)) + 2 * margin;
  img.height = static_cast<int>(std::ceil(chart.depth * px_per_mm)) + 2 * margin + band;
  CheckImageSize(img.width, img.height, "swatch chart preview");
  img.rgb.assign(img.Pixels() * 3, 235);
  const int scale = std::max(1, px_per_mm / 2);
  DrawText(img, margin, margin / 2, "back of the bed (seen from above)", scale, {80, 80, 80});
  DrawText(img, margin, img.height - margin / 2 - TextHeight(scale), "front", scale, {80, 80, 80});
  const double pitch = chart.size + chart.gap;
  const int side = static_cast<int>(std::lround(chart.size * px_per_mm));
  for (const ChartSwatch& s : chart.swatches) {
    const color::Vec3<double> lab = km.Lab(s.fractions.data());
    const color::Vec3<double> srgb = color::LabToSrgb(lab);
    const int x0 = margin + static_cast<int>(std::lround(s.column * pitch * px_per_mm));
    const int y0 = margin + band / 2 + static_cast<int>(std::lround(s.row * pitch * px_per_mm));
    for (int y = y0; y < std::min(y0 + side, img.height); ++y)
      for (int x = x0; x < std::min(x0 + side, img.width); ++x)
        for (int c = 0; c < 3; ++c)
          img.rgb[3 * (static_cast<std::size_t>(y) * img.width + x) + c] =
              static_cast<std::uint8_t>(std::lround(std::clamp(srgb[c], 0.0, 1.0) * 255));
    const std::string label = std::to_string(s.number);
    const std::array<std::uint8_t, 3> ink = lab[0] > 55
                                                ? std::array<std::uint8_t, 3>{0, 0, 0}
                                                : std::array<std::uint8_t, 3>{255, 255, 255};
    DrawText(img, x0 + (side - TextWidth(label, scale)) / 2, y0 + (side - TextHeight(scale)) / 2,
             label, scale, ink);
  }
  return img;
}

}  // namespace fusedep
