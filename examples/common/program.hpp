/// \file
/// Small helpers the examples' programs share besides the report (report.hpp): the
/// comma-separated lists of their command lines and the wall-clock time of an offline step.
#pragma once

#include <chrono>
#include <sstream>
#include <string>
#include <vector>

namespace gpmpc::examples {

/// The items of a comma-separated list ("LPV-EM,NL-EM"), in order; empty items are dropped.
inline std::vector<std::string> comma_separated(const std::string& list) {
  std::vector<std::string> items;
  std::stringstream s(list);
  for (std::string item; std::getline(s, item, ',');)
    if (!item.empty()) items.push_back(item);
  return items;
}

/// Wall-clock seconds from `start` to now (steady clock).
inline double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace gpmpc::examples
