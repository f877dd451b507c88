/// \file
/// The dense QP: min ½xᵀHx + fᵀx + constant  s.t.  lower ≤ A x ≤ upper,  lb ≤ x ≤ ub.
/// It is the condensed form of a stage-structured MPC QP (qp/condensing.hpp) and the input of
/// the dense active-set solver (qp/dense/solver.hpp).
#pragma once

#include <cmath>
#include <stdexcept>
#include <string>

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

  Index n() const { return H.rows(); }
  Index m() const { return A.rows(); }

  /// An n-variable, m-row problem with H = I, all other data zero and all bounds infinite.
  static Qp sized(Index n, Index m) {
    Qp qp;
    qp.H = MatrixXd::Identity(n, n);
    qp.f = VectorXd::Zero(n);
    qp.A = MatrixXd::Zero(m, n);
    qp.lower = VectorXd::Constant(m, -infinity);
    qp.upper = VectorXd::Constant(m, infinity);
    qp.lb = VectorXd::Constant(n, -infinity);
    qp.ub = VectorXd::Constant(n, infinity);
    return qp;
  }

  /// Whether the matrix data are valid: H square and symmetric (within 1e-10 relative), A of
  /// n columns (or no row), no NaN/Inf in H, A. Does not allocate or throw.
  bool has_valid_matrices() const {
    const Index n_ = n();
    if (H.cols() != n_ || (A.cols() != n_ && A.rows() > 0)) return false;
    if (!H.allFinite() || !A.allFinite()) return false;
    const double scale = 1.0 + H.cwiseAbs().maxCoeff();
    return n_ == 0 || (H - H.transpose()).cwiseAbs().maxCoeff() <= 1e-10 * scale;
  }

  /// Whether the vector data fit n and m and hold no NaN (±∞ allowed in the bounds, not in
  /// f). Does not allocate or throw.
  bool has_valid_vectors() const { return detail::has_valid_vectors(*this); }

  /// Checks the matrix data as has_valid_matrices() does.
  /// \throws std::invalid_argument naming the field.
  void validate_matrices() const {
    if (has_valid_matrices()) return;
    const Index n_ = n();
    if (H.cols() != n_) fail("H", "is " + dims(H) + ", expected square");
    if (A.cols() != n_ && A.rows() > 0)
      fail("A", "is " + dims(A) + ", expected m×" + std::to_string(n_));
    if (!H.allFinite()) fail("H", "has a NaN or infinite entry");
    if (!A.allFinite()) fail("A", "has a NaN or infinite entry");
    const double scale = 1.0 + H.cwiseAbs().maxCoeff();
    if (n_ > 0 && ((H - H.transpose()).cwiseAbs().maxCoeff() > 1e-10 * scale))
      fail("H", "is not symmetric");
  }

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

 private:
  [[noreturn]] static void fail(const char* field, const std::string& what) {
    throw std::invalid_argument(std::string("dense QP: ") + field + " " + what);
  }
  static std::string dims(const MatrixXd& M) {
    return std::to_string(M.rows()) + "×" + std::to_string(M.cols());
  }
};

}  // namespace gpmpc::qp::dense
