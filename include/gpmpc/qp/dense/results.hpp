/// \file
/// What a dense QP solve returns: status, primal solution, objective, iterations, active set
/// and the multipliers.
#pragma once

#include "gpmpc/qp/common.hpp"

namespace gpmpc::qp::dense {

/// Result of dense::Solver::solve(). Sized at setup; solve() only overwrites it.
///
/// Sign convention of the multipliers (one signed number per two-sided constraint):
/// stationarity reads H x + f + Aᵀ y_rows + y_bounds = 0, with y > 0 where the upper side is
/// active, y < 0 where the lower side is active and y = 0 on inactive constraints.
struct Result {
  /// How the last solve ended.
  Status status = Status::not_set_up;
  VectorXd x;              ///< n, primal solution (the last iterate unless status is optimal).
  double objective = 0.0;  ///< ½xᵀHx + fᵀx + constant at x.
  int iterations = 0;      ///< Active-set changes and steps taken by this solve.
  VectorXd y_bounds;       ///< n, signed multipliers of lb ≤ x ≤ ub.
  VectorXd y_rows;         ///< m, signed multipliers of lower ≤ A x ≤ upper.
  ActiveSet active;        ///< Active set at x; pass it to solve(warm_start) next time.
};

}  // namespace gpmpc::qp::dense
