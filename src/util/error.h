// The one exception type fusedep throws for bad input or failed I/O: a message a user can act on.
#pragma once
#include <stdexcept>
#include <string>

namespace fusedep {

// Thrown by the library for anything the user can fix (bad file, bad option, bad value).
// The command line catches it once, prints what(), and exits non-zero.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

}  // namespace fusedep
