// The solver's log kept off the terminal (solver_log.h).
#include "calib/solver_log.h"

#include <glog/logging.h>

#include <mutex>

namespace fusedep {

void QuietSolverLog() {
  static std::once_flag once;
  std::call_once(once, [] {
    FLAGS_minloglevel = google::GLOG_FATAL;
    FLAGS_stderrthreshold = google::GLOG_FATAL;
    FLAGS_logtostderr = false;
    FLAGS_alsologtostderr = false;
  });
}

}  // namespace fusedep
