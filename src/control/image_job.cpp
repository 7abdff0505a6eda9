// The job of an image along a path.
#include "control/image_job.h"

namespace fusedep {

Job ImageJob(const Path& path, const GamutMapped& mapped, const KubelkaMunk& km,
             const NozzleParams& nozzle) {
  Job job;
  job.km = &km;
  job.nozzle = nozzle;
  job.target_lab = path.ToPathOrder(mapped.lab, 3);
  job.inverse.materials = km.materials();
  job.inverse.w = path.ToPathOrder(mapped.mixtures.w, km.materials());
  job.weight.assign(static_cast<std::size_t>(path.steps()), 1.0f);
  return job;
}

}  // namespace fusedep
