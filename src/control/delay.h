// One step of the delay rule (delay.cpp states it and the measurements behind it), for the
// controller and for anything that issues delay's command state by state (the learned policy's
// delay-residual action, learn/env.h).
#pragma once

#include "color/kubelka_munk.h"

namespace fusedep {

// The delay rule's command u (n values on the simplex) for the chamber p (n values: P_t, the
// chamber u mixes into), the inverse mixture a of the pixel it first reaches and that pixel's
// target colour (CIELAB, 3 values), with mixing ratio xi and feedback beta (DelayOptions). u may
// alias neither p nor a.
void DelayStep(const KubelkaMunk& km, const double* p, const double* a, const float* target, int n,
               double xi, double beta, double* u);

}  // namespace fusedep
