/// \file
/// Input-rate limits of a stage QP: |u_{i+1}[c] − u_i[c]| ≤ δ_c and, relative to the input
/// applied last, |u₀[c] − u_previous[c]| ≤ δ_c. They couple stages, so only a solver that takes
/// rows across stages solves them (StageQpSolver::set_rate_limits(); the multiple-shooting
/// form, qp/multiple_shooting.hpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "gpmpc/qp/common.hpp"

namespace gpmpc::qp {

/// Input-rate limits |u_{i+1}[c] − u_i[c]| ≤ delta[c] for i = 0 … Np−2 (one two-sided row per
/// pair of stages and limited component) and, if u_previous is given, |u₀[c] − u_previous[c]| ≤
/// delta[c] (the input applied last, a row on u₀ alone).
struct RateLimits {
  VectorXd delta;       ///< nu, ≥ 0; +∞: that component is not limited. Empty: no limits.
  VectorXd u_previous;  ///< nu, or empty: no row on the first move.
  /// The rows on the first move are kept but unbounded (−∞ ≤ u₀ ≤ +∞): the input applied last
  /// is not known (e.g. at the first control step), and a problem whose u_previous becomes
  /// known later keeps its structure. Needs u_previous (its values are then not read).
  bool first_move_free = false;
};

/// Whether `rates` limits some component (a finite δ).
inline bool limits_any(const RateLimits& rates) {
  for (Index c = 0; c < rates.delta.size(); ++c)
    if (std::isfinite(rates.delta[c])) return true;
  return false;
}

/// Number of rate rows `rates` adds to a problem of horizon Np.
inline Index rate_rows(const RateLimits& rates, Index horizon) {
  Index limited = 0;
  for (Index c = 0; c < rates.delta.size(); ++c) limited += std::isfinite(rates.delta[c]) ? 1 : 0;
  const Index pairs = std::max<Index>(horizon - 1, 0) + (rates.u_previous.size() > 0 ? 1 : 0);
  return limited * pairs;
}

/// Whether `b` has the rows of `a`: the same limited components and first-move rows (the
/// values of δ, u_previous and first_move_free may differ). Does not allocate.
inline bool same_rate_rows(const RateLimits& a, const RateLimits& b) {
  if (a.delta.size() != b.delta.size() || a.u_previous.size() != b.u_previous.size()) return false;
  for (Index c = 0; c < a.delta.size(); ++c)
    if (std::isfinite(a.delta[c]) != std::isfinite(b.delta[c])) return false;
  return true;
}

/// What is wrong with `rates` for a problem with nu inputs, or nullptr. Does not allocate.
inline const char* rate_limits_problem(const RateLimits& rates, Index nu) {
  if (rates.delta.size() != 0 && rates.delta.size() != nu) return "delta must have size nu";
  if (rates.u_previous.size() != 0 && (rates.u_previous.size() != nu || rates.delta.size() == 0))
    return "u_previous needs delta and size nu";
  if (rates.first_move_free && rates.u_previous.size() == 0)
    return "first_move_free needs u_previous (the rows it keeps)";
  for (Index c = 0; c < rates.delta.size(); ++c)
    if (!(rates.delta[c] >= 0.0)) return "delta has a negative or NaN entry";
  if (!rates.u_previous.allFinite()) return "u_previous is not finite";
  return nullptr;
}

/// Checks `rates` for a problem with nu inputs.
/// \throws std::invalid_argument naming the field.
inline void validate(const RateLimits& rates, Index nu) {
  if (const char* what = rate_limits_problem(rates, nu))
    throw std::invalid_argument(std::string("rate limits: ") + what +
                                " (nu = " + std::to_string(nu) + ")");
}

}  // namespace gpmpc::qp
