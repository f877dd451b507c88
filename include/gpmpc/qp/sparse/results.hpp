/// \file
/// What a sparse (stage-structured) QP solve returns: status, the stage trajectories,
/// objective, iterations, active set and the multipliers.
#pragma once

#include "gpmpc/qp/common.hpp"

namespace gpmpc::qp::sparse {

/// Result of sparse::Solver::solve(). Sized at setup; solve() only overwrites it.
///
/// Multipliers, one signed number per constraint (indexing of qp/sparse/model.hpp): with the
/// dynamics eliminated, stationarity of the condensed problem reads H U + f + Aᵀ y_rows +
/// y_bounds = 0 (y > 0 at the upper side, y < 0 at the lower side), as in dense::Result.
struct Result {
  /// How the last solve ended.
  Status status = Status::not_set_up;
  MatrixXd u;              ///< nu × Np, inputs (column i = u_i).
  MatrixXd x;              ///< nx × (Np+1), states x₀ … x_N.
  double objective = 0.0;  ///< Stage-wise cost at (x, u).
  int iterations = 0;      ///< Active-set changes and steps taken by this solve.
  VectorXd y_bounds;       ///< Np·nu, signed multipliers of the input bounds.
  VectorXd y_rows;         ///< m, signed multipliers of the general rows.
  ActiveSet active;        ///< Active set in the shared indexing; pass it to solve(warm).
};

}  // namespace gpmpc::qp::sparse
