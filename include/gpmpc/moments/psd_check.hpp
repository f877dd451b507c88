/// \file
/// The library's run-time test of "positive semidefinite up to rounding" for a covariance: the
/// moments' input Σw (MomentStatus::covariance_not_psd) and every Σx of a propagation
/// (PropagationStatus::covariance_not_psd).
#pragma once

#include <algorithm>
#include <cmath>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/fwd.hpp"
#include "gpmpc/moments/detail/cholesky.hpp"

namespace gpmpc {

/// Whether a symmetric n × n matrix A is positive semidefinite within rounding: A + δI with
/// δ = 1e-9 · max(1, ‖A‖∞) (‖·‖∞ the largest row sum of |A|) has a Cholesky factor, that is
/// (up to rounding at the boundary) λmin(A) ≥ −δ. A semidefinite A (a state the noise does not
/// reach, a GP input that is a deterministic function of others) passes with its rounding-level
/// eigenvalues of either sign; a clearly indefinite one does not. The factorisation tells this
/// for a fraction of an eigensolver's cost. Buffers sized at construction; accepts() does not
/// allocate. Not thread-safe (it owns its buffers).
class PsdCheck {
 public:
  /// δ / max(1, ‖A‖∞).
  static constexpr double relative_tolerance = 1e-9;

  /// Buffers for n × n matrices.
  explicit PsdCheck(Index n) : shifted_(MatrixXd::Identity(n, n)), factor_(n) {
    factor_.compute(shifted_);  // so that a copy never reads an unset factorisation status
  }

  /// ‖a‖∞ of a finite n × n matrix.
  static double infinity_norm(const MatrixXd& a) { return a.cwiseAbs().rowwise().sum().maxCoeff(); }

  /// For a finite symmetric `a` (n × n, double or AD scalars, whose values are tested; its
  /// lower triangle read) whose ‖a‖∞ is `norm`.
  template <typename Derived>
  bool accepts(const Eigen::MatrixBase<Derived>& a, double norm) {
    copy_values(a);
    return shifted_has_factor(norm);
  }
  /// The same, computing ‖a‖∞.
  template <typename Derived>
  bool accepts(const Eigen::MatrixBase<Derived>& a) {
    copy_values(a);
    return shifted_has_factor(infinity_norm(shifted_));
  }

 private:
  template <typename Derived>
  void copy_values(const Eigen::MatrixBase<Derived>& a) {
    for (Index j = 0; j < a.cols(); ++j)
      for (Index i = 0; i < a.rows(); ++i) shifted_(i, j) = value_of(a(i, j));
  }
  // Whether shifted_ (holding A) + δI has a Cholesky factor.
  bool shifted_has_factor(double norm) {
    shifted_.diagonal().array() += relative_tolerance * std::max(1.0, norm);
    return factor_.compute(shifted_);
  }

  MatrixXd shifted_;                    // A + δI
  detail::CholeskyTpl<double> factor_;  // its factor
};

}  // namespace gpmpc
