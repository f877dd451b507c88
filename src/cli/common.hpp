// What the subcommands of `gpmpc` share: CLI11 validators that say what is wanted, and the
// JSON of Eigen vectors and matrices.
#pragma once

#include <CLI/CLI.hpp>
#include <charconv>
#include <nlohmann/json.hpp>
#include <string>

#include "csv.hpp"
#include "gpmpc/fwd.hpp"

namespace gpmpc::cli {

// Keys in the documented order ("mean", "cov", "cross_cov"), not alphabetical.
using ordered_json = nlohmann::ordered_json;

// CLI11's own range checks print their bounds as 300-digit numbers; these say what is wanted.
inline CLI::Validator integer_at_least(unsigned long long min) {
  return CLI::Validator(
      [min](std::string& text) -> std::string {
        unsigned long long v = 0;
        const char* end = text.data() + text.size();
        const auto [ptr, ec] = std::from_chars(text.data(), end, v);
        if (ec != std::errc() || ptr != end || v < min)
          return "expected an integer >= " + std::to_string(min) + ", got '" + text + "'";
        return {};
      },
      "");
}

inline CLI::Validator fraction() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!parse_number(text, v) || v < 0 || v > 1)
          return "expected a number in [0, 1], got '" + text + "'";
        return {};
      },
      "");
}

inline CLI::Validator non_negative() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!parse_number(text, v) || v < 0) return "expected a number >= 0, got '" + text + "'";
        return {};
      },
      "");
}

inline CLI::Validator positive() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!parse_number(text, v) || !(v > 0)) return "expected a number > 0, got '" + text + "'";
        return {};
      },
      "");
}

template <typename Derived>
ordered_json vector_json(const Eigen::MatrixBase<Derived>& v) {
  ordered_json out = ordered_json::array();
  for (Index i = 0; i < v.size(); ++i) out.push_back(double(v[i]));
  return out;
}

template <typename Derived>
ordered_json matrix_json(const Eigen::MatrixBase<Derived>& m) {
  ordered_json out = ordered_json::array();
  for (Index r = 0; r < m.rows(); ++r) out.push_back(vector_json(m.row(r)));
  return out;
}

}  // namespace gpmpc::cli
