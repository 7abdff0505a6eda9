// The nozzle's volumes from a scan or photo of the printed test plate.
//
// 1. Registration (RegisterScan). The ArUco markers of the layout are found with OpenCV
//    (calib/markers.h), in the image and, when too few are there, in its mirror image (a flat-bed
//    scan sees the plate from below). At least kMinMarkers of the layout's markers must be
//    found; a homography from plate mm to image pixels (rotation, scale, perspective) is
//    estimated from their corners with RANSAC, and the corners' RMS distance from where it puts
//    them must stay below a quarter of a bead width, else the scan is not of this layout.
// 2. Sampling (SampleProfiles). Along each test line, every half bead width from the last
//    `reference_length` mm before the first step to the line's end, away from the rows' ends
//    (1.5 bead widths), the scan's linear-light colour is averaged over 3 x 3 points within an
//    eighth of a bead width of the bead's centre line (so the base beside a bead stays out of
//    the samples even at 150 dpi).
// 3. Colour normalisation. The line's pure A and pure B colours are the per-channel medians of
//    its samples in the reference windows. The scanner is taken to be affine per channel in
//    linear light, so a sample of mixture fraction f (of B) is predicted as
//        m(f) = m_A + (m_B - m_A) * (R(f) - R_A) / (R_B - R_A)      per channel,
//    with R the Kubelka-Munk reflectance of (1 - f) A + f B (channels where the model's R_A and
//    R_B differ by less than 0.02 are left out). Each sample's f is the least-squares solution
//    over f in [-0.25, 1.25] (R extended linearly outside [0, 1], so noise is not clipped).
//    A colour cast, the scanner's gain and the base showing between beads cancel out. Each
//    residual is weighed by how fast the predicted colour moves with f at the modelled f
//    (LineProfile::weight), so that f near pure black, where a little white changes the colour
//    little, counts less; the weights come from a first, unweighted fit, so they do not follow
//    the noise.
// 4. Fits (FitNozzleProfiles). The commanded fraction of B steps 0 -> 1 at volume 0 (the step
//    A->B, at x = (s - step_ab) * bead area) and 1 -> 0 at X2 = (step_ba - step_ab) * bead area.
//    The nozzle is linear, so the deposit is f(x) = h(x) - h(x - X2) with h its step response:
//      eq. 2 in volume (exponential):   h(x) = 1 - exp(-(x - V_dead) / V_mix) for x > V_dead
//      delay plus linear ramp:          h(x) = clamp((x - D) / R, 0, 1)
//    Both are fitted to every line's samples at once by Ceres (Levenberg-Marquardt, Huber loss
//    at 0.1) from the best point of a grid; each parameter's 1-sigma uncertainty is from the
//    Jacobian at the optimum (Ceres' covariance, scaled by the residual variance; samples along a
//    line are correlated by blur, so it is a lower bound). The model with the smaller RMS
//    residual fits better.
#pragma once
#include <array>
#include <nlohmann/json_fwd.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/nozzle_plate.h"
#include "color/materials.h"
#include "image/image.h"

namespace fusedep {

inline constexpr int kMinMarkers = 3;
inline constexpr int kWeightTable = 101;

struct ScanRegistration {
  cv::Matx33d plate_to_image;  // homography: plate mm (x, y, 1) to image pixels
  std::vector<int> ids;        // the layout markers found
  std::vector<std::array<cv::Point2f, 4>> corners;  // their corners in the image
  bool mirrored = false;                            // found in the mirror image
  double rms_px = 0;                                // corner reprojection RMS
  double px_per_mm = 0;                             // mean scale
  cv::Point2d ToImage(PlatePoint p) const;
};

// Throws Error when fewer than kMinMarkers are found or they do not fit the layout.
ScanRegistration RegisterScan(const Image& scan, const PlateLayout& layout);

struct LineProfile {
  int line = 0;
  std::vector<double> s;  // path positions, mm
  std::vector<double> f;  // measured fraction of B
  // |d colour / d f| over |colour B - colour A| at f = k / (kWeightTable - 1): how well the
  // colour pins f down there. The fit weighs each residual by it at the modelled f (so it is close
  // to a least-squares fit in colour); empty: every sample weighs 1.
  std::vector<double> weight;
  std::array<double, 3> pure_a{}, pure_b{};  // measured linear colours of the references
};

// Throws Error when a line's pure colours do not differ as the materials say they should.
std::vector<LineProfile> SampleProfiles(const Image& scan, const ScanRegistration& registration,
                                        const PlateLayout& layout, const Materials& materials);

struct FitParameter {
  double value = 0, sigma = 0;
};

struct ModelFit {
  std::string model;          // "exponential" (eq. 2) or "ramp"
  FitParameter delay, width;  // exponential: V_dead, V_mix; ramp: D, R (mm^3)
  double rms = 0;             // RMS of the weighted residuals (mixture fraction)
  std::vector<double> line_rms;
  int samples = 0;
  bool converged = false;
};

// The deposited fraction of B at volume x after the A->B step, for a step back at x2.
double ExponentialProfile(double x, double x2, double dead, double mixing);
double RampProfile(double x, double x2, double delay, double ramp);

// Fits one model ("exponential" or "ramp") to the profiles.
ModelFit FitProfiles(const std::vector<LineProfile>& profiles, const PlateLayout& layout,
                     const std::string& model);

struct NozzleFit {
  ScanRegistration registration;
  std::vector<LineProfile> profiles;
  ModelFit exponential, ramp;
  std::string better;  // the model with the smaller RMS
  std::vector<std::string> warnings;
};

// Sets `better` and the warnings (a lag beyond what the plate resolves, a fit not converged).
void JudgeNozzleFit(NozzleFit& fit, const PlateLayout& layout);
// The whole fit: RegisterScan, SampleProfiles, both FitProfiles, JudgeNozzleFit.
NozzleFit FitNozzleScan(const Image& scan, const PlateLayout& layout, const Materials& materials);

// The nozzle file (paint/nozzle_units.h's format) with its provenance.
nlohmann::json FittedNozzleJson(const NozzleFit& fit, const std::string& scan_name,
                                std::uint64_t scan_hash, const std::string& layout_name);
// The figures of the fit as JSON (the report's fit.json and the provenance's "fit").
nlohmann::json FitFiguresJson(const NozzleFit& fit);
// Measured against fitted profiles, one panel per line (SVG).
std::string FitReportSvg(const NozzleFit& fit, const PlateLayout& layout);
// The scan with the markers found and the sampled lines drawn on it.
Image RegistrationImage(const Image& scan, const NozzleFit& fit, const PlateLayout& layout);

}  // namespace fusedep
