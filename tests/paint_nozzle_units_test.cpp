// The nozzle in physical units: eq. 2 per volume, the pixel conversion, the nozzle file.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "paint/nozzle_units.h"
#include "support/temp_dir.h"
#include "util/error.h"

namespace fusedep {
namespace {

TEST(PaintNozzleUnits, StepParametersFollowTheVolumes) {
  const VolumeNozzle n{"", 5.0, 8.0, {}};
  const NozzleParams p = StepNozzle(n, 0.5);
  EXPECT_NEAR(p.xi, 1 - std::exp(-0.1), 1e-15);
  EXPECT_EQ(p.delay, 16);
  EXPECT_DOUBLE_EQ(StepVolume(n, 0.6), 8.0 / 13);  // nearest whole delay
  EXPECT_DOUBLE_EQ(StepVolume(VolumeNozzle{"", 5.0, 0.0, {}}, 0.6), 0.6);
}

// Eq. 2 with xi = 1 - exp(-dv / V_mix) and n = V_dead / dv samples one continuous model: the
// same commands at steps four times finer (each repeated four times, delay 4n) give the same
// chamber at every coarse step's end.
TEST(PaintNozzleUnits, StepsOfAnySizeSampleTheSameVolumeModel) {
  const VolumeNozzle n{"", 3.0, 2.4, {}};
  const double dv = 0.3;
  const NozzleParams coarse = StepNozzle(n, dv), fine = StepNozzle(n, dv / 4);
  ASSERT_EQ(coarse.delay, 8);
  ASSERT_EQ(fine.delay, 32);
  const int steps = 200, m = 3;
  Mixtures u(steps, m), uf(steps * 4, m);
  for (int t = 0; t < steps; ++t) {
    const double a = 0.5 + 0.5 * std::sin(t * 0.37), b = (t / 17) % 2 ? 0.8 : 0.1;
    const double row[3] = {a * (1 - b), (1 - a) * (1 - b), b};
    for (int i = 0; i < m; ++i) {
      u.row(t)[i] = row[i];
      for (int k = 0; k < 4; ++k) uf.row(4 * t + k)[i] = row[i];
    }
  }
  const Mixtures mc = NozzleForward(coarse, u), mf = NozzleForward(fine, uf);
  for (int t = 0; t < steps; ++t)
    for (int i = 0; i < m; ++i) ASSERT_NEAR(mc.row(t)[i], mf.row(4 * t + 3)[i], 1e-12) << t;
}

TEST(PaintNozzleUnits, PixelConversionRoundTripsThePapersNozzle) {
  const double pixel = PixelStepVolume(0.4, 0.4, 0.2);
  EXPECT_NEAR(pixel, 0.032, 1e-15);
  NozzleParams paper;
  paper.xi = 0.6;
  paper.delay = 5;
  const VolumeNozzle v = FromStepNozzle(paper, pixel);
  EXPECT_NEAR(v.mixing_volume, 0.0349, 5e-5);
  EXPECT_NEAR(v.dead_volume, 0.16, 1e-12);
  const NozzleParams back = PixelNozzle(v, 0.4, 0.4, 0.2);
  EXPECT_NEAR(back.xi, 0.6, 1e-12);
  EXPECT_EQ(back.delay, 5);
}

TEST(PaintNozzleUnits, ShippedFileLoadsAndBadFilesNameTheField) {
  const VolumeNozzle d = LoadVolumeNozzle(DefaultNozzlePath());
  EXPECT_GT(d.mixing_volume, 0);
  EXPECT_GT(d.dead_volume, 0);
  EXPECT_NE(d.name.find("guess"), std::string::npos);
  auto error = [](const nlohmann::json& j) {
    try {
      VolumeNozzleFromJson(j, "n.json");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error({{"dead_volume", 1}}).find("mixing_volume"), std::string::npos);
  EXPECT_NE(error({{"mixing_volume", 0}, {"dead_volume", 1}}).find("mixing_volume"),
            std::string::npos);
  EXPECT_NE(error({{"mixing_volume", 1}, {"dead_volume", -1}}).find("dead_volume"),
            std::string::npos);
  EXPECT_NE(error({{"mixing_volume", 1}, {"dead_volume", 1}, {"volume", 1}}).find("unknown key"),
            std::string::npos);
}

}  // namespace
}  // namespace fusedep
