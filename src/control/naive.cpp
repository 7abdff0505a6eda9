// The naive controller (the paper's baseline, section VI.C): each pixel's inverse mixture, fed
// at the step the pixel is deposited, as if mixing in the nozzle were instantaneous. A step of
// weight 0 gets the inverse of the next step that counts (FillUncountedSteps).
#include <memory>

#include "control/controller.h"

namespace fusedep {
namespace {

class NaiveController : public Controller {
 public:
  std::string name() const override { return "naive"; }

 protected:
  Mixtures DoPlan(const Job& job, const ControllerProgressFn& progress) override {
    Job filled;
    Mixtures u = FillUncountedSteps(job, filled) ? filled.inverse : job.inverse;  // u_t = inverse_t
    if (progress) progress(1.0, "");
    return u;
  }
};

}  // namespace

std::unique_ptr<Controller> MakeNaiveController(const ControllerOptions&) {
  return std::make_unique<NaiveController>();
}

}  // namespace fusedep
