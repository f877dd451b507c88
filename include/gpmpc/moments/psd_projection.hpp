/// \file
/// Projection of a small symmetric matrix onto the PSD cone, without allocation: the clean-up
/// that keeps Σz of eq. (10b)–(10c) (and JΣwJᵀ of eq. (9)) positive semi-definite against rounding.
#pragma once

#include <Eigen/Core>
#include <Eigen/Jacobi>
#include <cmath>
#include <limits>

#include "gpmpc/fwd.hpp"

namespace gpmpc {

/// Replaces a symmetric n × n matrix A = VΛVᵀ by V·max(Λ, 0)·Vᵀ, its nearest PSD matrix in the
/// Frobenius norm, when an eigenvalue is negative. Cyclic Jacobi in buffers sized at
/// construction: Eigen's SelfAdjointEigenSolver allocates a Householder workspace when it forms
/// eigenvectors, and n (the number of GP outputs) is small, so Jacobi costs next to nothing and
/// is accurate to ε‖A‖. Not thread-safe (it owns its buffers).
class PsdProjector {
 public:
  PsdProjector() = default;
  /// Buffers for n × n matrices.
  explicit PsdProjector(Index n) : work_(n, n), vectors_(n, n), scaled_(n, n), values_(n) {}

  /// Projects `a` (n × n, symmetric; only its values are read, both triangles) in place; it
  /// comes out exactly symmetric. Returns true if an eigenvalue was negative (and `a` changed).
  /// Does not allocate.
  bool project(Eigen::Ref<MatrixXd> a) {
    const Index n = a.rows();
    eigen_assert(n == work_.rows() && a.cols() == n && "PsdProjector: wrong size");
    work_ = a;
    vectors_.setIdentity();
    // Off-diagonal entries below ε·max|diag| are rounding noise (the rotations keep the
    // Frobenius norm); Jacobi converges quadratically, so the sweep cap is only a guard.
    const double tol =
        std::numeric_limits<double>::epsilon() * work_.diagonal().cwiseAbs().maxCoeff();
    for (int sweep = 0; sweep < 30; ++sweep) {
      bool rotated = false;
      for (Index q = 1; q < n; ++q)
        for (Index p = 0; p < q; ++p) {
          if (!(std::abs(work_(p, q)) > tol)) continue;
          Eigen::JacobiRotation<double> rot;
          rot.makeJacobi(work_, p, q);
          work_.applyOnTheLeft(p, q, rot.adjoint());
          work_.applyOnTheRight(p, q, rot);
          vectors_.applyOnTheRight(p, q, rot);
          rotated = true;
        }
      if (!rotated) break;
    }
    values_ = work_.diagonal();
    if (!(values_.minCoeff() < 0)) return false;
    scaled_.noalias() = vectors_ * values_.cwiseMax(0.0).asDiagonal();
    work_.noalias() = scaled_.lazyProduct(vectors_.transpose());
    for (Index c = 0; c < n; ++c)
      for (Index r = 0; r <= c; ++r) a(r, c) = a(c, r) = 0.5 * (work_(r, c) + work_(c, r));
    return true;
  }

  /// Eigenvalues of the matrix given to the last project(), unordered.
  const VectorXd& eigenvalues() const { return values_; }

 private:
  MatrixXd work_, vectors_, scaled_;
  VectorXd values_;
};

}  // namespace gpmpc
