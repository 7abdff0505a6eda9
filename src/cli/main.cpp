// The fusedep command line: parses options, runs one subcommand, reports errors once.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <exception>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include "cli/common.h"
#include "cli/printers.h"
#include "fusedep/version.h"
#include "util/error.h"
#include "util/files.h"
#include "util/text.h"

namespace {

// A command handles a few large arrays (a 1000 x 1000 print: several of 12 to 40 MB), made and
// dropped stage after stage. glibc serves blocks above 32 MB by mmap and returns them to the
// kernel on free, so each new one is page-faulted in afresh (a third of `print`'s CPU time on the
// VM this was measured on). Serving them from the heap and keeping freed memory there lets later
// stages reuse pages already mapped. Peak memory stays that of the largest live set plus
// fragmentation; the memory goes back to the system when the process ends.
void KeepFreedMemoryForReuse() {
#if defined(__GLIBC__)
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
#endif
}

}  // namespace

// Exit status (README "Exit status"): 0 success; 1 any error the user can fix (a bad file, a bad
// option or option value, a failed write); 2 an internal error (a bug); 3 `eval` left something
// out. Killed by SIGINT or SIGTERM, the process removes its temporary files and dies by the signal.
int main(int argc, char** argv) {
  KeepFreedMemoryForReuse();
  fusedep::RemoveTemporariesOnSignals();
  CLI::App app{
      "fusedep: plans, simulates and scores the feed rates of a fused (mixing) multi-material "
      "3D-printing nozzle, and writes G-code for it."};
  app.set_version_flag("--version", std::string("fusedep ") + fusedep::kVersion);
  app.require_subcommand(1);
  fusedep::cli::RegisterGamutCommand(app);
  fusedep::cli::RegisterSimulateCommand(app);
  fusedep::cli::RegisterPrintCommand(app);
  fusedep::cli::RegisterEvalCommand(app);
  fusedep::cli::RegisterPaintCommand(app);
  fusedep::cli::RegisterScoreCommand(app);
  fusedep::cli::RegisterCalibrateCommand(app);
  fusedep::cli::RegisterPrintersCommand(app);
#ifdef FUSEDEP_HAS_LEARN
  fusedep::cli::RegisterTrainCommand(app);
#endif
  try {
    app.parse(argc, argv);
  } catch (const CLI::RuntimeError& e) {  // a command's own exit status (eval's 3)
    return e.get_exit_code();
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0 through here; every bad option or value is status 1.
    if (e.get_exit_code() == 0) return app.exit(e);
    fmt::print(stderr, "fusedep: error: {} (see --help)\n", e.what());
    return 1;
  } catch (const fusedep::Error& e) {  // one line, whatever bytes a file put into it
    fmt::print(stderr, "fusedep: error: {}\n", fusedep::Printable(e.what(), 4096));
    return 1;
  } catch (const std::bad_alloc&) {
    fmt::print(stderr, "fusedep: error: out of memory\n");
    return 1;
  } catch (const std::exception& e) {
    fmt::print(stderr, "fusedep: internal error: {}\n", e.what());
    return 2;
  }
  return 0;
}
