// Registering a scan of the nozzle test plate by its markers and sampling the lines' mixture
// fractions (see scan_fit.h).
#include "calib/scan_fit.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/markers.h"
#include "color/kubelka_munk.h"
#include "util/error.h"

namespace fusedep {

namespace {

cv::Mat ToMat(const Image& image) {
  cv::Mat rgb(image.height, image.width, CV_8UC3, const_cast<std::uint8_t*>(image.rgb.data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

// The layout markers among those detected (each id once; a repeated id is left out).
std::vector<std::pair<const PlateMarker*, DetectedMarker>> Match(
    const std::vector<DetectedMarker>& found, const PlateLayout& layout) {
  std::vector<std::pair<const PlateMarker*, DetectedMarker>> out;
  for (const PlateMarker& m : layout.markers) {
    int count = 0;
    const DetectedMarker* hit = nullptr;
    for (const DetectedMarker& d : found)
      if (d.id == m.id) ++count, hit = &d;
    if (count == 1) out.push_back({&m, *hit});
  }
  return out;
}

std::string Ids(const PlateLayout& layout) {
  std::vector<int> ids;
  for (const PlateMarker& m : layout.markers) ids.push_back(m.id);
  return fmt::format("{}", fmt::join(ids, ", "));
}

// Linear-light RGB of an 8-bit sRGB image, as floats.
std::vector<float> LinearImage(const Image& image) {
  float lut[256];
  for (int i = 0; i < 256; ++i) lut[i] = static_cast<float>(color::SrgbToLinear(i / 255.0));
  std::vector<float> out(image.rgb.size());
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = lut[image.rgb[i]];
  return out;
}

// Bilinear sample of a linear image at pixel coordinates (pixel centres at integers); false
// outside the image.
bool Sample(const std::vector<float>& lin, int w, int h, cv::Point2d p, std::array<double, 3>& c) {
  if (!(p.x >= 0 && p.y >= 0 && p.x <= w - 1 && p.y <= h - 1)) return false;
  const int x0 = std::min(static_cast<int>(p.x), w - 2 < 0 ? 0 : w - 2);
  const int y0 = std::min(static_cast<int>(p.y), h - 2 < 0 ? 0 : h - 2);
  const double fx = p.x - x0, fy = p.y - y0;
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  for (int k = 0; k < 3; ++k) {
    auto at = [&](int x, int y) { return lin[(static_cast<std::size_t>(y) * w + x) * 3 + k]; };
    c[k] = (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x1, y0)) +
           fy * ((1 - fx) * at(x0, y1) + fx * at(x1, y1));
  }
  return true;
}

double Median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Measured fraction of B for each colour, by least squares over a table of f (scan_fit.h).
class FractionSolver {
 public:
  FractionSolver(const KubelkaMunk& km, int a, int b, const std::array<double, 3>& ma,
                 const std::array<double, 3>& mb)
      : ma_(ma), mb_(mb) {
    std::vector<double> w(static_cast<std::size_t>(km.materials()), 0.0);
    auto reflectance = [&](double f) {
      std::fill(w.begin(), w.end(), 0.0);
      w[static_cast<std::size_t>(a)] = 1 - f;
      w[static_cast<std::size_t>(b)] = f;
      return km.Reflectance(w.data());
    };
    const auto ra = reflectance(0), rb = reflectance(1);
    const auto ra1 = reflectance(0.01), rb1 = reflectance(0.99);
    for (int c = 0; c < 3; ++c) use_[c] = std::abs(rb[c] - ra[c]) > 0.02;
    for (int i = 0; i < kTable; ++i) {
      const double f = kLow + i * (kHigh - kLow) / (kTable - 1);
      std::array<double, 3> r;
      if (f < 0) {
        for (int c = 0; c < 3; ++c) r[c] = ra[c] + f * (ra1[c] - ra[c]) / 0.01;
      } else if (f > 1) {
        for (int c = 0; c < 3; ++c) r[c] = rb[c] + (f - 1) * (rb[c] - rb1[c]) / 0.01;
      } else {
        const auto rr = reflectance(f);
        r = {rr[0], rr[1], rr[2]};
      }
      for (int c = 0; c < 3; ++c)
        table_[i][c] = use_[c] ? ma[c] + (mb[c] - ma[c]) * (r[c] - ra[c]) / (rb[c] - ra[c]) : 0;
    }
  }
  bool usable() const { return use_[0] || use_[1] || use_[2]; }
  // The fraction whose predicted colour is nearest m.
  double Solve(const std::array<double, 3>& m) const {
    int best = 0;
    double best_e = 1e300;
    for (int i = 0; i < kTable; ++i) {
      double e = 0;
      for (int c = 0; c < 3; ++c)
        if (use_[c]) e += (m[c] - table_[i][c]) * (m[c] - table_[i][c]);
      if (e < best_e) best_e = e, best = i;
    }
    return kLow + best * (kHigh - kLow) / (kTable - 1);
  }
  // How fast the predicted colour moves with f at f in [0, 1], relative to the straight line
  // from A to B (1 for a colour linear in f).
  double WeightAt(double f) const {
    const int i = static_cast<int>(std::lround((f - kLow) / (kHigh - kLow) * (kTable - 1)));
    const int lo = std::max(0, i - 1), hi = std::min(kTable - 1, i + 1);
    double slope = 0, span = 0;
    for (int c = 0; c < 3; ++c)
      if (use_[c]) {
        slope += std::pow(table_[hi][c] - table_[lo][c], 2);
        span += std::pow(mb_[c] - ma_[c], 2);
      }
    const double df = (hi - lo) * (kHigh - kLow) / (kTable - 1);
    return std::clamp(std::sqrt(slope / span) / df, 0.05, 5.0);
  }

 private:
  static constexpr int kTable = 1501;
  static constexpr double kLow = -0.25, kHigh = 1.25;
  std::array<double, 3> ma_, mb_;
  bool use_[3] = {false, false, false};
  std::array<std::array<double, 3>, kTable> table_;
};

}  // namespace

cv::Point2d ScanRegistration::ToImage(PlatePoint p) const {
  const cv::Vec3d v = plate_to_image * cv::Vec3d(p.x, p.y, 1);
  return {v[0] / v[2], v[1] / v[2]};
}

ScanRegistration RegisterScan(const Image& scan, const PlateLayout& layout) {
  const cv::Mat bgr = ToMat(scan);
  ScanRegistration r;
  auto matched = Match(DetectMarkers(bgr, layout.dictionary), layout);
  if (static_cast<int>(matched.size()) < kMinMarkers) {
    cv::Mat flipped;
    cv::flip(bgr, flipped, 1);
    auto mirror = Match(DetectMarkers(flipped, layout.dictionary), layout);
    if (mirror.size() > matched.size()) {
      for (auto& [m, d] : mirror)
        for (cv::Point2f& c : d.corners) c.x = static_cast<float>(scan.width - 1) - c.x;
      matched = mirror;
      r.mirrored = true;
    }
  }
  if (static_cast<int>(matched.size()) < kMinMarkers)
    throw Error(fmt::format(
        "found {} of the plate's {} markers (ids {}) in the scan; at least {} must be visible "
        "(is the whole plate in the picture, sharp, at 150 dpi or more?)",
        matched.size(), layout.markers.size(), Ids(layout), kMinMarkers));
  std::vector<cv::Point2f> plate, image;
  double side_px = 0, side_mm = 0;
  for (const auto& [m, d] : matched) {
    r.ids.push_back(m->id);
    r.corners.push_back(d.corners);
    for (int k = 0; k < 4; ++k) {
      plate.push_back({static_cast<float>(m->corners[k].x), static_cast<float>(m->corners[k].y)});
      // The detector's corners sit half a pixel right of and below the convention the sampling
      // uses (pixel centres at integers): on rendered scans the plate lands 0.3 to 0.6 px off
      // without this shift, within 0.2 px with it.
      image.push_back(d.corners[k] - cv::Point2f(0.5f, 0.5f));
      const int n = (k + 1) % 4;
      side_px += cv::norm(d.corners[n] - d.corners[k]);
      side_mm += std::hypot(m->corners[n].x - m->corners[k].x, m->corners[n].y - m->corners[k].y);
    }
  }
  r.px_per_mm = side_px / side_mm;
  const double tolerance = 0.25 * layout.bead_width * r.px_per_mm;
  const cv::Mat h = cv::findHomography(plate, image, cv::RANSAC, std::max(2.0, tolerance));
  if (h.empty())
    throw Error(
        "the markers found do not fit the layout's positions (no homography): is the scan "
        "of the plate this layout describes?");
  h.convertTo(cv::Mat(3, 3, CV_64F, r.plate_to_image.val), CV_64F);
  double sum = 0;
  for (std::size_t i = 0; i < plate.size(); ++i) {
    const cv::Point2d q = r.ToImage({plate[i].x, plate[i].y});
    sum += std::pow(q.x - image[i].x, 2) + std::pow(q.y - image[i].y, 2);
  }
  r.rms_px = std::sqrt(sum / plate.size());
  if (!(r.rms_px <= tolerance))
    throw Error(fmt::format(
        "the markers found do not fit the layout's positions (RMS {:.2f} mm off): is the scan of "
        "the plate this layout describes?",
        r.rms_px / r.px_per_mm));
  return r;
}

std::vector<LineProfile> SampleProfiles(const Image& scan, const ScanRegistration& reg,
                                        const PlateLayout& layout, const Materials& materials) {
  MatchPlateMaterials(layout, materials);
  const KubelkaMunk km(SubsetMaterials(materials, layout.materials));
  const std::vector<float> lin = LinearImage(scan);
  const double w = layout.bead_width, ds = w / 2;
  std::vector<LineProfile> out;
  for (std::size_t li = 0; li < layout.lines.size(); ++li) {
    const PlateLine& line = layout.lines[li];
    const PlateStroke& stroke = layout.strokes[static_cast<std::size_t>(line.stroke)];
    std::vector<double> corners{0};
    for (std::size_t i = 1; i < stroke.path.size(); ++i)
      corners.push_back(corners.back() + std::hypot(stroke.path[i].x - stroke.path[i - 1].x,
                                                    stroke.path[i].y - stroke.path[i - 1].y));
    LineProfile p;
    p.line = static_cast<int>(li);
    std::vector<std::array<double, 3>> colours;
    for (double s = line.step_ab - layout.reference_length; s <= line.length; s += ds) {
      bool near_corner = false;
      for (double c : corners) near_corner = near_corner || std::abs(s - c) < 1.5 * w;
      if (near_corner) continue;
      std::array<double, 3> sum{0, 0, 0};
      int n = 0;
      for (double along : {-ds / 3, 0.0, ds / 3})
        for (double across : {-w / 8, 0.0, w / 8}) {
          PlatePoint dir;
          const PlatePoint q = stroke.At(s + along, &dir);
          std::array<double, 3> c;
          if (!Sample(lin, scan.width, scan.height,
                      reg.ToImage({q.x - dir.y * across, q.y + dir.x * across}), c))
            continue;
          for (int k = 0; k < 3; ++k) sum[k] += c[k];
          ++n;
        }
      if (n < 9) continue;  // off the picture
      p.s.push_back(s);
      colours.push_back({sum[0] / n, sum[1] / n, sum[2] / n});
    }
    auto reference = [&](const std::vector<std::pair<double, double>>& windows) {
      std::array<std::vector<double>, 3> v;
      for (std::size_t i = 0; i < p.s.size(); ++i)
        for (const auto& [s0, s1] : windows)
          if (p.s[i] >= s0 && p.s[i] <= s1)
            for (int k = 0; k < 3; ++k) v[k].push_back(colours[i][k]);
      if (v[0].size() < 3)
        throw Error(fmt::format("line {}: its reference segments are not in the scan", li + 1));
      return std::array<double, 3>{Median(v[0]), Median(v[1]), Median(v[2])};
    };
    p.pure_a = reference(line.reference_a);
    p.pure_b = reference(line.reference_b);
    const double contrast =
        std::hypot(p.pure_b[0] - p.pure_a[0], p.pure_b[1] - p.pure_a[1], p.pure_b[2] - p.pure_a[2]);
    const FractionSolver solver(km, line.a, line.b, p.pure_a, p.pure_b);
    if (!(contrast > 0.02) || !solver.usable())
      throw Error(fmt::format(
          "line {} ({} to {}): its pure segments look alike in the scan (linear RGB distance "
          "{:.3f}): is the scan of the plate this layout describes?",
          li + 1, layout.materials[line.a], layout.materials[line.b], contrast));
    for (const auto& c : colours) p.f.push_back(solver.Solve(c));
    for (int k = 0; k < kWeightTable; ++k)
      p.weight.push_back(solver.WeightAt(k / (kWeightTable - 1.0)));
    out.push_back(std::move(p));
  }
  return out;
}

}  // namespace fusedep
