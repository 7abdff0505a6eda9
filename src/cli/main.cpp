// The fusedep command line: parses options, runs one subcommand, reports errors once.
#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <cstdio>

#include "fusedep/version.h"
#include "util/error.h"

int main(int argc, char** argv) {
  CLI::App app{"fusedep: deposition policies for fused multi-material 3D printing"};
  app.set_version_flag("--version", std::string("fusedep ") + fusedep::kVersion);
  app.require_subcommand(1);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return 0;
}
