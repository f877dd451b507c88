/// \file
/// Input-rate limits of a stage QP: |u_{i+1}[c] − u_i[c]| ≤ δ_c and, relative to the input
/// applied last, |u₀[c] − u_previous[c]| ≤ δ_c. They couple stages, so only a solver that takes
/// rows across stages solves them (StageQpSolver::set_rate_limits(); the multiple-shooting
/// form, qp/multiple_shooting.hpp).
#pragma once

#include <cmath>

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
bool limits_any(const RateLimits& rates);

/// Number of rate rows `rates` adds to a problem of horizon Np.
Index rate_rows(const RateLimits& rates, Index horizon);

/// Whether `b` has the rows of `a`: the same limited components and first-move rows (the
/// values of δ, u_previous and first_move_free may differ). Does not allocate.
bool same_rate_rows(const RateLimits& a, const RateLimits& b);

/// What is wrong with `rates` for a problem with nu inputs, or nullptr. Does not allocate.
const char* rate_limits_problem(const RateLimits& rates, Index nu);

/// The rows of `rates` on a problem of horizon Np, in the order every form that takes them
/// appends them (qp/multiple_shooting.hpp, qp/condensing.hpp): for each limited component c its
/// first-move row (with u_previous) and then its Np − 1 rows on consecutive stages. Calls
/// entry(row, stage, c, ±1) for each nonzero: row counts from 0 over the rate rows, and the
/// entry multiplies u_stage[c]. Does not allocate.
template <typename Entry>
void for_each_rate_entry(const RateLimits& rates, Index horizon, Entry&& entry) {
  Index row = 0;
  for (Index c = 0; c < rates.delta.size(); ++c) {
    if (!std::isfinite(rates.delta[c])) continue;
    if (rates.u_previous.size() != 0) entry(row++, Index(0), c, 1.0);
    for (Index i = 0; i + 1 < horizon; ++i, ++row) {
      entry(row, i + 1, c, 1.0);
      entry(row, i, c, -1.0);
    }
  }
}

/// Writes the bounds of the rows of for_each_rate_entry() into lower and upper (rate_rows()
/// entries each): ±δ on consecutive stages, u_previous ± δ on the first move (±∞ when it is
/// free). Does not allocate.
template <typename Lower, typename Upper>
void write_rate_bounds(const RateLimits& rates, Index horizon, Lower&& lower, Upper&& upper) {
  Index row = 0;
  for (Index c = 0; c < rates.delta.size(); ++c) {
    const double delta = rates.delta[c];
    if (!std::isfinite(delta)) continue;
    if (rates.u_previous.size() != 0) {
      lower[row] = rates.first_move_free ? -infinity : rates.u_previous[c] - delta;
      upper[row++] = rates.first_move_free ? infinity : rates.u_previous[c] + delta;
    }
    for (Index i = 0; i + 1 < horizon; ++i, ++row) {
      lower[row] = -delta;
      upper[row] = delta;
    }
  }
}

/// `rates` on the lifted inputs (u, σ) of a problem with soft rows (qp/soft_lifting.hpp), nw ≥
/// nu per stage: the slacks are not limited. Allocates.
RateLimits lift_rate_limits(const RateLimits& rates, Index nw);

/// Copies the values of `rates` into `lifted`, lift_rate_limits() of limits with the same
/// rows. Does not allocate.
void assign_lifted_values(const RateLimits& rates, RateLimits& lifted);

/// What the set_rate_limits() of a solver that takes rate rows does with `given`
/// (StageQpSolver::set_rate_limits()): before setup they become `rates`; after it only values
/// of the same rows are taken, into `rates` and its lifted copy `lifted` (lift_rate_limits()),
/// without allocating. Returns whether `given` was taken.
bool take_rate_limits(const RateLimits& given, bool set_up, RateLimits& rates, RateLimits& lifted);

/// Checks `rates` for a problem with nu inputs.
/// \throws std::invalid_argument naming the field.
void validate(const RateLimits& rates, Index nu);

}  // namespace gpmpc::qp
