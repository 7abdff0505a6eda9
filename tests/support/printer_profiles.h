// The shipped printer profiles as test parameters.
#pragma once
#include <gtest/gtest.h>

#include <cctype>
#include <string>
#include <vector>

#include "print/printer.h"

namespace fusedep::testing {

// The names of data/printers/*.json, sorted.
inline std::vector<std::string> ProfileNames() {
  std::vector<std::string> names;
  for (const auto& [name, path] : PrinterProfiles()) names.push_back(name);
  return names;
}

// A test name for a profile's parameter ("diamond-3" -> "diamond_3").
inline std::string ProfileTestName(const ::testing::TestParamInfo<std::string>& param) {
  std::string s = param.param;
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return s;
}

}  // namespace fusedep::testing
