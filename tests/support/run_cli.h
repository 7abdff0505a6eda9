// Runs the fusedep command line from tests and captures its exit status and output.
#pragma once
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace fusedep::testing {

struct CliResult {
  int status = -1;     // exit status, or -1 if the process did not exit normally
  std::string output;  // stdout and stderr together
};

// Runs a command line through the shell, stdout and stderr together, stdin empty.
inline CliResult RunCommand(const std::string& command) {
  const std::string cmd = command + " 2>&1 </dev/null";
  CliResult r;
  FILE* pipe = ::popen(cmd.c_str(), "r");
  if (!pipe) return r;
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int raw = ::pclose(pipe);
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  return r;
}

// Runs `fusedep <args>` through the shell (args are passed as written: quote paths yourself),
// with the environment variables in `env` (e.g. "FUSEDEP_CACHE_DIR=/tmp/x").
inline CliResult RunFusedep(const std::string& args, const std::string& env = "") {
  return RunCommand(env + " " + FUSEDEP_BINARY + " " + args);
}

inline std::string Quote(const std::string& s) { return "'" + s + "'"; }

// Whether the binary under test has the learning layer (a build with LibTorch): only then does
// it have the `train` command and the `learned` planner.
// (`fusedep --help` lists the subcommands one a line, each after two spaces.)
inline bool FusedepHasLearned() {
  const CliResult r = RunFusedep("--help");
  return r.status == 0 && r.output.find("\n  train ") != std::string::npos;
}

// What `fusedep eval` says of the learned planner in a build without it (it skips it, exit 3).
inline constexpr const char* kLearnedUnavailable =
    "controller 'learned' is not available in this build";

}  // namespace fusedep::testing
