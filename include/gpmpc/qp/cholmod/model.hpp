/// \file
/// The general sparse QP: min ½xᵀHx + fᵀx + constant  s.t.  lower ≤ A x ≤ upper,  lb ≤ x ≤ ub,
/// with H and A sparse. The dense QP of qp/dense/model.hpp with sparse matrices: the input of
/// the CHOLMOD-based dual active-set solver (qp/cholmod/solver.hpp), e.g. the multiple-shooting
/// form of an MPC QP (qp/multiple_shooting.hpp), whose rows may couple any stages.
#pragma once

#include <Eigen/SparseCore>

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/dense/model.hpp"
#include "gpmpc/qp/detail/model_vectors.hpp"

namespace gpmpc::qp::cholmod {

/// Column-major sparse matrix with int indices (CHOLMOD's int interface reads its arrays).
using SparseMatrix = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;

/// Sparse QP with n variables and m general two-sided rows. Infinite bounds (±qp::infinity)
/// mean "no bound"; lower == upper makes an equality row.
struct Qp {
  SparseMatrix H;  ///< n×n, symmetric, both triangles stored; positive definite, or not_convex.
  VectorXd f;      ///< n, linear cost.
  SparseMatrix A;  ///< m×n, general constraint rows.
  VectorXd lower;  ///< m, lower bounds of A x (−∞ allowed).
  VectorXd upper;  ///< m, upper bounds of A x (+∞ allowed).
  VectorXd lb;     ///< n, lower bounds of x (−∞ allowed).
  VectorXd ub;     ///< n, upper bounds of x (+∞ allowed).
  double constant = 0.0;  ///< Objective offset.

  Index n() const { return H.rows(); }  ///< Number of variables.
  Index m() const { return A.rows(); }  ///< Number of general rows.

  /// An n-variable, m-row problem with H = I, all other data zero and all bounds infinite.
  static Qp sized(Index n, Index m);

  /// The sparse copy of a dense QP (its exact zeros are not stored).
  static Qp from_dense(const dense::Qp& d);

  /// The dense copy (for the dense solver and the tests' references).
  dense::Qp to_dense() const;

  /// Whether the matrix data are valid: H square and symmetric (within 1e-10 relative to its
  /// largest entry), A of n columns, no NaN/Inf stored in H or A. Does not allocate or throw.
  bool has_valid_matrices() const { return matrix_problem() == nullptr; }

  /// Whether the vector data fit n and m and hold no NaN (±∞ allowed in the bounds, not in
  /// f). Does not allocate or throw.
  bool has_valid_vectors() const { return detail::has_valid_vectors(*this); }

  /// Checks the matrix data as has_valid_matrices() does.
  /// \throws std::invalid_argument naming the field.
  void validate_matrices() const;

  /// Checks the vector data as has_valid_vectors() does. lower > upper is not an error here
  /// (the solver reports Status::infeasible).
  /// \throws std::invalid_argument naming the field.
  void validate_vectors() const { detail::validate_vectors(*this, "sparse QP"); }

  /// validate_matrices() and validate_vectors().
  void validate() const {
    validate_matrices();
    validate_vectors();
  }

 private:
  /// What is wrong with H or A, or nullptr. Symmetry is checked entry by entry through the
  /// column-major storage of H (H(j, i) is found by a binary search of column i).
  const char* matrix_problem() const;
};

}  // namespace gpmpc::qp::cholmod
