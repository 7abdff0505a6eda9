// The nozzle calibration: the test plate's G-code read back as firmware runs it (steps and marker
// cells where the layout says), its layout file, and the fit of the nozzle's volumes from scans
// rendered with known volumes and then degraded with OpenCV (blur, noise, rotation, scale,
// perspective, a colour cast, a mirror), and the errors for scans that cannot be registered.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <opencv2/aruco.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/nozzle_plate.h"
#include "calib/plate_render.h"
#include "calib/scan_fit.h"
#include "support/painted_gcode.h"
#include "util/error.h"

namespace fusedep {
namespace {

using testing::PaintData;
using testing::RunGcode;
using testing::RunMove;
using testing::RunProgram;

const Materials& Cmykw() {
  static const Materials m = LoadMaterials(PaintData("data/materials/cmykw-pla.json"));
  return m;
}

const PrinterDescription& Printer() {
  static const PrinterDescription p = LoadPrinter(PaintData("data/printers/mixing-5.json"));
  return p;
}

// A small plate (three pairs, lags up to 20 mm^3) so that each scan renders in well under a
// second at 150 dpi.
PlateOptions SmallPlate() {
  PlateOptions o;
  o.pairs = ParsePairs("cyan:magenta,yellow:black,black:white", Cmykw());
  o.bead_width = 1.0;
  o.layer_height = 0.4;
  o.lag_volume = 20;
  o.row_length = 60;
  return o;
}

const PlateLayout& Layout() {
  static const PlateLayout l = MakeNozzlePlate(Printer(), Cmykw(), SmallPlate());
  return l;
}

constexpr double kDpi = 150;

Image Render(const VolumeNozzle& n) { return RenderPlateScan(Layout(), Cmykw(), n, kDpi); }

// --- degradations of a scan, with OpenCV -----------------------------------------------------

cv::Mat ToMat(const Image& img) {
  cv::Mat m(img.height, img.width, CV_8UC3);
  std::copy(img.rgb.begin(), img.rgb.end(), m.data);
  return m;
}

Image FromMat(const cv::Mat& m) {
  Image img;
  img.width = m.cols;
  img.height = m.rows;
  img.rgb.assign(m.data, m.data + m.total() * 3);
  return img;
}

struct Degradation {
  std::string name;
  double blur = 0;         // Gaussian sigma, px
  double noise = 0;        // Gaussian sigma, 8-bit units
  double rotate = 0;       // degrees
  double scale = 1;        // resize factor
  double perspective = 0;  // fraction of the width by which the top edge is narrowed
  bool cast = false;       // per-channel gain and offset
  bool mirror = false;     // seen from below, as on a flat-bed scanner
};

Image Degrade(const Image& in, const Degradation& d) {
  cv::Mat m = ToMat(in);
  const cv::Scalar lid(120, 120, 120);
  if (d.mirror) cv::flip(m, m, 1);
  if (d.perspective > 0) {
    const float w = static_cast<float>(m.cols), h = static_cast<float>(m.rows);
    const float inset = static_cast<float>(d.perspective) * w;
    const cv::Point2f from[4] = {{0, 0}, {w, 0}, {w, h}, {0, h}};
    const cv::Point2f to[4] = {{inset, 0}, {w - inset, 0}, {w, h}, {0, h}};
    cv::warpPerspective(m, m, cv::getPerspectiveTransform(from, to), m.size(), cv::INTER_LINEAR,
                        cv::BORDER_CONSTANT, lid);
  }
  if (d.rotate != 0 || d.scale != 1) {
    const double diag = std::hypot(m.cols, m.rows) * d.scale;
    const cv::Size size(static_cast<int>(diag), static_cast<int>(diag));
    cv::Mat r = cv::getRotationMatrix2D({m.cols / 2.0f, m.rows / 2.0f}, d.rotate, d.scale);
    r.at<double>(0, 2) += (size.width - m.cols) / 2.0;
    r.at<double>(1, 2) += (size.height - m.rows) / 2.0;
    cv::warpAffine(m, m, r, size, cv::INTER_AREA, cv::BORDER_CONSTANT, lid);
  }
  if (d.blur > 0) cv::GaussianBlur(m, m, cv::Size(0, 0), d.blur);
  if (d.cast) {
    cv::Mat f;
    m.convertTo(f, CV_32FC3);
    cv::multiply(f, cv::Scalar(0.92, 0.85, 1.0), f);  // R, G, B gains
    cv::add(f, cv::Scalar(10, 4, 0), f);
    f.convertTo(m, CV_8UC3);
  }
  if (d.noise > 0) {
    cv::Mat noise(m.size(), CV_32FC3), f;
    cv::RNG rng(1234);
    rng.fill(noise, cv::RNG::NORMAL, 0, d.noise);
    m.convertTo(f, CV_32FC3);
    f += noise;
    f.convertTo(m, CV_8UC3);  // saturates
  }
  return FromMat(m);
}

void ExpectRecovered(const NozzleFit& fit, const VolumeNozzle& truth, double tolerance) {
  EXPECT_NEAR(fit.exponential.delay.value, truth.dead_volume, tolerance * truth.dead_volume);
  EXPECT_NEAR(fit.exponential.width.value, truth.mixing_volume, tolerance * truth.mixing_volume);
  EXPECT_GT(fit.exponential.delay.sigma, 0);
  EXPECT_GT(fit.exponential.width.sigma, 0);
  EXPECT_TRUE(std::isfinite(fit.exponential.delay.sigma));
  EXPECT_TRUE(fit.exponential.converged);
  EXPECT_EQ(fit.better, "exponential");  // the scans are rendered with eq. 2
  EXPECT_LT(fit.exponential.rms, fit.ramp.rms);
}

// --- fits --------------------------------------------------------------------------------------

TEST(CalibNozzle, CleanRenderGivesBackItsVolumes) {
  for (const VolumeNozzle& truth :
       {VolumeNozzle{"", 2.0, 5.0, {}}, VolumeNozzle{"", 2.5, 1.5, {}}}) {
    const NozzleFit fit = FitNozzleScan(Render(truth), Layout(), Cmykw());
    SCOPED_TRACE(truth.dead_volume);
    ExpectRecovered(fit, truth, 0.03);
    EXPECT_EQ(fit.registration.ids.size(), Layout().markers.size());
    EXPECT_FALSE(fit.registration.mirrored);
    EXPECT_TRUE(fit.warnings.empty());
  }
}

// The plate's lead-in is planned: from the chamber's start (the nozzle's default mixture, equal
// parts) its first purge strip brings the chamber to the lightest material before the base, and
// the base is laid in it, as long as the nozzle's dead + 6 mixing volume is within the plate's
// lag volume (20 mm^3 / 1.25 here); a nozzle of more lag leaves the start's mix in the base.
TEST(CalibNozzle, TheFirstPurgeFlushesTheChamberFromItsStart) {
  const PlateLayout& l = Layout();
  ASSERT_GE(l.strokes.size(), 2u);
  ASSERT_EQ(l.strokes[0].section, "purge: " + l.materials[l.lightest]);
  const auto lightest = static_cast<std::size_t>(l.lightest);
  // Dead + 6 mixing: 4 + 6 x 2 = 16 mm^3 = 20 / 1.25 (flushed to within e^-6 = 0.25 %); and
  // 10 + 6 x 5 = 40 mm^3, twice the plate's lag.
  for (const auto& [nozzle, flushed] : {std::pair{VolumeNozzle{"", 2.0, 4.0, {}}, true},
                                        {VolumeNozzle{"", 5.0, 10.0, {}}, false}}) {
    SCOPED_TRACE(nozzle.dead_volume);
    const PlateDeposit d = SimulatePlate(l, nozzle, 0.2);
    const auto purge_end = static_cast<std::size_t>(l.strokes[0].Length() / d.step) - 1;
    const auto base_end =
        static_cast<std::size_t>((l.strokes[0].Length() + l.strokes[1].Length()) / d.step) - 1;
    EXPECT_NEAR(d.chamber.row(0)[lightest], 1.0 / l.materials.size(), 1e-3);  // the start: even
    double worst = 1;
    for (std::size_t t = purge_end; t <= base_end; ++t)
      worst = std::min(worst, d.chamber.row(t)[lightest]);
    // (40 mm^3 of lag: the purge's 26 mm^3 leave e^-(26 - 10) / 5 = 4 % of the start, 0.967.)
    if (flushed)
      EXPECT_GT(worst, 1 - std::exp(-6.0) - 1e-3);
    else
      EXPECT_LT(worst, 1 - std::exp(-6.0) - 1e-3);
  }
}

class CalibNozzleDegraded : public ::testing::TestWithParam<Degradation> {};

TEST_P(CalibNozzleDegraded, FitRecoversBothVolumesWithinTenPercent) {
  const VolumeNozzle truth{"", 2.0, 5.0, {}};
  static const Image clean = Render(truth);
  const Image scan = Degrade(clean, GetParam());
  const NozzleFit fit = FitNozzleScan(scan, Layout(), Cmykw());
  ExpectRecovered(fit, truth, 0.10);
  EXPECT_EQ(fit.registration.mirrored, GetParam().mirror);
}

INSTANTIATE_TEST_SUITE_P(Scans, CalibNozzleDegraded,
                         ::testing::Values(Degradation{"blur", 1.5}, Degradation{"noise", 0, 8},
                                           Degradation{"rotate", 0, 0, 4},
                                           Degradation{"scale", 0, 0, 0, 0.75},
                                           Degradation{"perspective", 0, 0, 0, 1, 0.03},
                                           Degradation{"cast", 0, 0, 0, 1, 0, true},
                                           Degradation{"mirror", 0, 0, 0, 1, 0, false, true},
                                           Degradation{"all", 1.0, 6, -3, 0.85, 0.02, true, true}),
                         [](const auto& param_info) { return param_info.param.name; });

// The fit of profiles built from each model directly (no image): each model recovers its own
// parameters and fits its own data better than the other.
TEST(CalibNozzle, EachModelFitsItsOwnProfilesBest) {
  const PlateLayout& l = Layout();
  for (const bool ramp : {false, true}) {
    std::vector<LineProfile> profiles;
    const double d = 4.0, w = ramp ? 9.0 : 2.5;
    cv::RNG rng(7);
    for (std::size_t k = 0; k < l.lines.size(); ++k) {
      LineProfile p;
      p.line = static_cast<int>(k);
      const PlateLine& line = l.lines[k];
      const double x2 = (line.step_ba - line.step_ab) * l.BeadArea();
      for (double s = line.step_ab - 10; s < line.length; s += 0.5) {
        const double x = (s - line.step_ab) * l.BeadArea();
        p.s.push_back(s);
        p.f.push_back((ramp ? RampProfile(x, x2, d, w) : ExponentialProfile(x, x2, d, w)) +
                      rng.gaussian(0.02));
      }
      profiles.push_back(p);
    }
    const ModelFit own = FitProfiles(profiles, l, ramp ? "ramp" : "exponential");
    const ModelFit other = FitProfiles(profiles, l, ramp ? "exponential" : "ramp");
    EXPECT_NEAR(own.delay.value, d, 0.02 * d) << ramp;
    EXPECT_NEAR(own.width.value, w, 0.02 * w) << ramp;
    EXPECT_NEAR(own.rms, 0.02, 0.002) << ramp;  // the noise put in
    EXPECT_LT(own.rms, other.rms) << ramp;
    // The 1-sigma uncertainties match the scatter of the estimate: within 4 sigma of the truth.
    EXPECT_LT(std::abs(own.delay.value - d), 4 * own.delay.sigma) << ramp;
    EXPECT_LT(std::abs(own.width.value - w), 4 * own.width.sigma) << ramp;
  }
}

// A nozzle slower than the plate resolves is fitted with a warning that says how to size it.
TEST(CalibNozzle, LagBeyondThePlateIsAWarning) {
  const VolumeNozzle truth{"", 4.0, 6.0, {}};  // 6 + 6 x 4 = 30 > 20 mm^3
  const NozzleFit fit = FitNozzleScan(Render(truth), Layout(), Cmykw());
  ASSERT_FALSE(fit.warnings.empty());
  EXPECT_NE(fit.warnings[0].find("--lag-volume"), std::string::npos) << fit.warnings[0];
}

// --- scans that cannot be registered -------------------------------------------------------------

std::string ErrorOf(const Image& scan, const PlateLayout& layout) {
  try {
    FitNozzleScan(scan, layout, Cmykw());
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(CalibNozzle, ScanWithoutItsMarkersIsAClearError) {
  const Image clean = Render(VolumeNozzle{"", 2.0, 5.0, {}});
  // The middle of the plate only: the markers at its sides are cropped off.
  cv::Mat m = ToMat(clean);
  const int side = static_cast<int>(0.3 * m.cols);
  const Image cropped = FromMat(m(cv::Rect(side, 0, m.cols - 2 * side, m.rows)).clone());
  const std::string e = ErrorOf(cropped, Layout());
  EXPECT_NE(e.find("found 0 of the plate's 4 markers"), std::string::npos) << e;
  // Blurred beyond reading.
  const std::string blurred = ErrorOf(Degrade(clean, Degradation{"", 12}), Layout());
  EXPECT_NE(blurred.find("markers"), std::string::npos) << blurred;
  EXPECT_EQ(blurred.find('\n'), std::string::npos);
}

TEST(CalibNozzle, ScanOfAnotherLayoutIsAClearError) {
  PlateOptions o = SmallPlate();
  o.row_length = 80;  // the same markers, further apart
  const PlateLayout other = MakeNozzlePlate(Printer(), Cmykw(), o);
  const Image scan = RenderPlateScan(other, Cmykw(), VolumeNozzle{"", 2.0, 5.0, {}}, kDpi);
  const std::string e = ErrorOf(scan, Layout());
  EXPECT_NE(e.find("do not fit the layout"), std::string::npos) << e;
}

// --- the plate's G-code and layout ---------------------------------------------------------------

// The extruding moves of each "; --- SECTION ---" of the program.
std::map<std::string, std::vector<RunMove>> MovesBySection(const RunProgram& prog) {
  std::map<std::string, std::vector<RunMove>> out;
  std::string section;
  std::size_t next = 0;
  for (std::size_t i = 0; i < prog.lines.size(); ++i) {
    const std::string& line = prog.lines[i];
    if (line.rfind("; --- ", 0) == 0) section = line.substr(6, line.size() - 10);
    while (next < prog.moves.size() && prog.moves[next].line == static_cast<int>(i)) {
      if (prog.moves[next].deposit > 0) out[section].push_back(prog.moves[next]);
      ++next;
    }
  }
  return out;
}

double Distance(const RunMove& m, double px, double py) {
  const double dx = m.x1 - m.x0, dy = m.y1 - m.y0, len2 = dx * dx + dy * dy;
  const double f =
      len2 > 0 ? std::clamp(((px - m.x0) * dx + (py - m.y0) * dy) / len2, 0.0, 1.0) : 0;
  return std::hypot(m.x0 + f * dx - px, m.y0 + f * dy - py);
}

class CalibPlateGcode : public ::testing::TestWithParam<std::pair<GcodeFlavor, MarlinMixing>> {};

TEST_P(CalibPlateGcode, StepsAndMarkerCellsAreWhereTheLayoutSays) {
  PrinterDescription printer = Printer();
  printer.marlin_mixing = GetParam().second;
  const PlateLayout& l = Layout();
  const std::string gcode = WritePlateGcode(l, printer, GetParam().first);
  const RunProgram prog = RunGcode(gcode, l.materials.size());
  const auto sections = MovesBySection(prog);
  const double e_per_mm = l.BeadArea() / printer.FilamentArea();
  auto pure = [&](const std::vector<double>& mix, int material) {
    for (std::size_t i = 0; i < mix.size(); ++i)
      if (std::abs(mix[i] - (static_cast<int>(i) == material ? 1.0 : 0.0)) > 1e-9) return false;
    return true;
  };
  for (std::size_t k = 0; k < l.lines.size(); ++k) {
    const PlateLine& line = l.lines[k];
    const std::string name = fmt::format("line {}: {} -> {} -> {}", k + 1, l.materials[line.a],
                                         l.materials[line.b], l.materials[line.a]);
    ASSERT_TRUE(sections.count(name)) << name;
    const auto& moves = sections.at(name);
    const PlatePoint start = l.strokes[line.stroke].At(0),
                     end = l.strokes[line.stroke].At(line.length);
    EXPECT_NEAR(moves.front().x0, start.x, 1e-3);
    EXPECT_NEAR(moves.front().y0, start.y, 1e-3);
    EXPECT_NEAR(moves.back().x1, end.x, 1e-3);
    EXPECT_NEAR(moves.back().y1, end.y, 1e-3);
    // Walk the moves as the nozzle does: where does the mix in force change?
    double s = 0, e = 0;
    std::vector<double> changes;
    int material = line.a;
    EXPECT_TRUE(pure(moves.front().mix, line.a)) << name;
    for (const RunMove& m : moves) {
      EXPECT_LT(std::abs(m.z1 - 2 * l.layer_height), 1e-6);
      const int now = pure(m.mix, line.a) ? line.a : pure(m.mix, line.b) ? line.b : -1;
      ASSERT_NE(now, -1) << m.text;
      if (now != material) changes.push_back(s);
      material = now;
      s += std::hypot(m.x1 - m.x0, m.y1 - m.y0);
      e += m.e;
    }
    ASSERT_EQ(changes.size(), 2u) << name;
    EXPECT_NEAR(changes[0], line.step_ab, 2e-3) << name;
    EXPECT_NEAR(changes[1], line.step_ba, 2e-3) << name;
    EXPECT_NEAR(s, line.length, 2e-3);
    EXPECT_NEAR(e, line.length * e_per_mm, 1e-4);
  }
  // Every cell of every marker, from OpenCV's own drawing of the marker: the centre of a black
  // cell lies on a bead of the darkest material, the centre of a white one on none.
  const auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_50);
  for (const PlateMarker& mk : l.markers) {
    const auto& moves = sections.at(fmt::format("marker {}", mk.id));
    cv::Mat bits;
    dict->drawMarker(mk.id, 6, bits, 1);
    const double cell = l.marker_cell;
    int black = 0;
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) {
        const double x = mk.corners[0].x + (c + 0.5) * cell, y = mk.corners[0].y - (r + 0.5) * cell;
        for (double oy : {-0.4, 0.0, 0.4}) {
          double nearest = 1e9;
          const RunMove* bead = nullptr;
          for (const RunMove& m : moves)
            if (Distance(m, x, y + oy * cell) < nearest)
              nearest = Distance(m, x, y + oy * cell), bead = &m;
          if (bits.at<uchar>(r, c) < 128) {
            EXPECT_LE(nearest, l.bead_width / 2 + 1e-6) << mk.id << " " << r << " " << c;
            EXPECT_TRUE(pure(bead->mix, l.darkest));
          } else {
            EXPECT_GT(nearest, l.bead_width / 2 - 1e-6) << mk.id << " " << r << " " << c;
          }
        }
        black += bits.at<uchar>(r, c) < 128;
      }
    EXPECT_EQ(static_cast<int>(mk.cells.size()), black);
    EXPECT_NEAR(mk.corners[1].x - mk.corners[0].x, 6 * cell, 1e-9);
  }
  // The base layer covers the plate in the lightest material.
  const auto& base = sections.at("base layer");
  for (double fx : {0.01, 0.5, 0.99})
    for (double fy : {0.01, 0.5, 0.99}) {
      const double x = l.x0 + fx * (l.x1 - l.x0), y = l.y0 + fy * (l.y1 - l.y0);
      double nearest = 1e9;
      for (const RunMove& m : base) nearest = std::min(nearest, Distance(m, x, y));
      EXPECT_LE(nearest, l.bead_width / 2 + 1e-6) << x << " " << y;
    }
  for (const RunMove& m : base) EXPECT_TRUE(pure(m.mix, l.lightest));
  // Inside the bed.
  for (const RunMove& m : prog.moves)
    if (m.deposit > 0) {
      EXPECT_GE(std::min(m.x0, m.x1), 0);
      EXPECT_LE(std::max(m.x0, m.x1), (*printer.bed_size)[0]);
    }
}

INSTANTIATE_TEST_SUITE_P(Dialects, CalibPlateGcode,
                         ::testing::Values(std::pair{GcodeFlavor::kMarlin, MarlinMixing::kM165},
                                           std::pair{GcodeFlavor::kMarlin, MarlinMixing::kM163},
                                           std::pair{GcodeFlavor::kMarlin, MarlinMixing::kG1},
                                           std::pair{GcodeFlavor::kRrf, MarlinMixing::kM165}));

TEST(CalibNozzle, LayoutFileRoundTrips) {
  const PlateLayout& l = Layout();
  const nlohmann::json j = PlateLayoutToJson(l);
  const PlateLayout back = PlateLayoutFromJson(j, "layout");
  EXPECT_EQ(PlateLayoutToJson(back), j);
  EXPECT_EQ(back.lines.size(), 3u);
  nlohmann::json bad = j;
  bad["version"] = 7;
  EXPECT_THROW(PlateLayoutFromJson(bad, "layout"), Error);
  bad = j;
  bad["lines"][0]["steps"][0]["at"] = 1e9;
  EXPECT_THROW(PlateLayoutFromJson(bad, "layout"), Error);
  bad = j;
  bad["markers"][0]["corners"].erase(0);
  EXPECT_THROW(PlateLayoutFromJson(bad, "layout"), Error);
}

// --- bounds: every plate and layout finishes, in bounded time and memory ------------------------

std::string PlateError(const PlateOptions& o) {
  try {
    MakeNozzlePlate(Printer(), Cmykw(), o);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Each of these hung (a walk along the plate whose step boundary fell a rounding error behind it
// at metres of bead, making pieces of negative length) or ran out of memory; each runs in a child
// process that an alarm ends after 20 s, so a regression fails instead of hanging the suite.
TEST(CalibNozzleBounds, SlowNozzlePlatesRenderTheirPreview) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  for (const double lag : {60.0, 79.0, 120.0, 200.0}) {
    EXPECT_EXIT(
        {
          ::alarm(20);
          PlateOptions o;
          o.lag_volume = lag;  // the default plate otherwise, as `calibrate plate --lag-volume`
          const PlateLayout layout = MakeNozzlePlate(Printer(), Cmykw(), o);
          const Image preview = RenderPlateScan(layout, Cmykw(), VolumeNozzle{}, 50);
          std::exit(preview.width > 0 ? 0 : 3);
        },
        ::testing::ExitedWithCode(0), "")
        << "lag volume " << lag;
  }
}

TEST(CalibNozzleBounds, PlateSizeIsCheckedBeforeItIsLaidOut) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  PlateOptions fine;
  fine.bead_width = 0.0001;  // segments of 38 / (0.0001 x 0.3) = 1.3e6 mm of bead
  PlateOptions flat;
  flat.layer_height = 1e-9;  // 4.8e10 mm a segment: the row count overflowed an int
  for (const PlateOptions& o : {fine, flat})
    EXPECT_EXIT(
        {
          ::alarm(20);
          const std::string e = PlateError(o);
          std::exit(e.find("would hold") != std::string::npos &&
                            e.find("--bead-width") != std::string::npos
                        ? 0
                        : 3);
        },
        ::testing::ExitedWithCode(0), "");
  EXPECT_EQ(PlateError(PlateOptions{}), "");  // the default plate is well inside
}

// A dead volume of 1e-6 mm^3 made every step 1e-6 mm^3 (StepVolume makes the dead volume a whole
// number of steps): 3.7e9 steps for the default plate. The step bound holds after that rounding.
TEST(CalibNozzleBounds, ATinyDeadVolumeIsAnErrorNotGigabytes) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  for (const double dead : {1e-6, 1e-300})
    EXPECT_EXIT(
        {
          ::alarm(20);
          try {
            SimulatePlate(Layout(), VolumeNozzle{"", 5.0, dead, {}}, 0.25);
          } catch (const Error& e) {
            std::exit(std::string(e.what()).find("more than the 4000000") != std::string::npos ? 0
                                                                                               : 3);
          }
          std::exit(4);
        },
        ::testing::ExitedWithCode(0), "")
        << dead;
  // A dead volume of 0 steps at the wanted size; one of 8 mm^3 at a whole fraction of it.
  EXPECT_NO_THROW(SimulatePlate(Layout(), VolumeNozzle{"", 5.0, 0.0, {}}, 0.25));
}

// A layout whose bead was edited no longer says where the plate's volumes are: its fit came out
// as nonsense (mixing volume 4.75e-05 mm^3, RMS 2.82 in fractions of [0, 1]) and its render ran
// out of memory. A layout must agree with itself and stay within the plate's bounds.
TEST(CalibNozzleBounds, EditedLayoutsAreRefused) {
  const nlohmann::json j = PlateLayoutToJson(Layout());
  auto error = [](const nlohmann::json& bad) {
    try {
      PlateLayoutFromJson(bad, "layout.json");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  nlohmann::json bad = j;
  bad["layer_height"] = 1e-9;
  EXPECT_NE(error(bad).find("do not agree with the layout's lag_volume"), std::string::npos)
      << error(bad);
  bad["layer_height"] = 1e5;
  EXPECT_NE(error(bad).find("at most 5"), std::string::npos) << error(bad);
  bad = j;
  bad["layer_height"] = j["layer_height"].get<double>() * 2;  // within the bounds, not agreeing
  EXPECT_NE(error(bad).find("do not agree"), std::string::npos) << error(bad);
  bad = j;
  for (int k = 0; k < 5000; ++k) bad["lines"].push_back(j["lines"][0]);
  EXPECT_NE(error(bad).find("two test lines"), std::string::npos) << error(bad);
  EXPECT_EQ(error(j), "");
}

TEST(CalibNozzle, BadPairsAreErrors) {
  EXPECT_THROW(ParsePairs("cyan:teal", Cmykw()), Error);
  EXPECT_THROW(ParsePairs("cyan", Cmykw()), Error);
  EXPECT_THROW(ParsePairs("cyan:cyan", Cmykw()), Error);
  EXPECT_EQ(ParsePairs("black:white", Cmykw()), (std::vector<std::pair<int, int>>{{3, 4}}));
}

}  // namespace
}  // namespace fusedep
