// An image as one source of planner jobs: its gamut-mapped pixels put in the order of a path.
#pragma once
#include "color/gamut.h"
#include "control/controller.h"
#include "print/path.h"

namespace fusedep {

// The job of printing a gamut-mapped image (raster order, as GamutMap::Map returns it) along
// `path`: targets and inverse mixtures in path order, every weight 1 (each pixel counts the
// same). Borrows `km`.
Job ImageJob(const Path& path, const GamutMapped& mapped, const KubelkaMunk& km,
             const NozzleParams& nozzle);

}  // namespace fusedep
