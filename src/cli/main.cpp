// The fusedep command line: parses options, runs one subcommand, reports errors once.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <exception>

#include "cli/common.h"
#include "fusedep/version.h"
#include "util/error.h"

int main(int argc, char** argv) {
  CLI::App app{
      "fusedep: plans, simulates and scores the feed rates of a fused (mixing) multi-material "
      "3D-printing nozzle, and writes G-code for it."};
  app.set_version_flag("--version", std::string("fusedep ") + fusedep::kVersion);
  app.require_subcommand(1);
  fusedep::cli::RegisterGamutCommand(app);
  fusedep::cli::RegisterSimulateCommand(app);
  fusedep::cli::RegisterPrintCommand(app);
  fusedep::cli::RegisterEvalCommand(app);
  fusedep::cli::RegisterCliControllers();
#ifdef FUSEDEP_HAS_LEARN
  fusedep::cli::RegisterTrainCommand(app);
  fusedep::cli::RegisterLearnedController();
#endif
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const fusedep::Error& e) {
    fmt::print(stderr, "fusedep: error: {}\n", e.what());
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
