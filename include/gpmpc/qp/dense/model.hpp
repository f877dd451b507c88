/// \file
/// The dense QP: min ½xᵀHx + fᵀx + constant  s.t.  lower ≤ A x ≤ upper,  lb ≤ x ≤ ub.
/// It is the condensed form of a stage-structured MPC QP (qp/condensing.hpp) and the input of
/// the dense active-set solver (qp/dense/solver.hpp).
#pragma once

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/detail/model_vectors.hpp"

namespace gpmpc::qp::dense {

/// Dense QP with n variables and m general two-sided rows. Infinite bounds (±qp::infinity)
/// mean "no bound"; lower == upper makes an equality row.
struct Qp {
  MatrixXd H;      ///< n×n, symmetric; positive definite, or the solver reports not_convex.
  VectorXd f;      ///< n, linear cost.
  MatrixXd A;      ///< m×n, general constraint rows.
  VectorXd lower;  ///< m, lower bounds of A x (−∞ allowed).
  VectorXd upper;  ///< m, upper bounds of A x (+∞ allowed).
  VectorXd lb;     ///< n, lower bounds of x (−∞ allowed).
  VectorXd ub;     ///< n, upper bounds of x (+∞ allowed).
  double constant =
      0.0;  ///< Objective offset (condensing puts the cost of the free response here).

  Index n() const { return H.rows(); }  ///< Number of variables.
  Index m() const { return A.rows(); }  ///< Number of general rows.

  /// An n-variable, m-row problem with H = I, all other data zero and all bounds infinite.
  static Qp sized(Index n, Index m);

  /// Whether the matrix data are valid: H square and symmetric (within 1e-10 relative), A of
  /// n columns (or no row), no NaN/Inf in H, A. Does not allocate or throw.
  bool has_valid_matrices() const;

  /// Whether the vector data fit n and m and hold no NaN (±∞ allowed in the bounds, not in
  /// f). Does not allocate or throw.
  bool has_valid_vectors() const { return detail::has_valid_vectors(*this); }

  /// Checks the matrix data as has_valid_matrices() does.
  /// \throws std::invalid_argument naming the field.
  void validate_matrices() const;

  /// Checks the vector data as has_valid_vectors() does. lower > upper is not an error here:
  /// it makes the problem infeasible, which the solver reports as Status::infeasible. Does not
  /// allocate unless it throws.
  /// \throws std::invalid_argument naming the field.
  void validate_vectors() const { detail::validate_vectors(*this, "dense QP"); }

  /// validate_matrices() and validate_vectors().
  void validate() const {
    validate_matrices();
    validate_vectors();
  }
};

}  // namespace gpmpc::qp::dense
