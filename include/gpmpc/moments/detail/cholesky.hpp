/// \file
/// The Cholesky factorisation of the exact moments' D × D matrices (Σw + Λi, M of (10f)) and
/// the triangular solves with it.
#pragma once

#include <Eigen/Cholesky>
#include <cmath>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/fwd.hpp"
#include "gpmpc/moments/detail/scalar_ops.hpp"

namespace gpmpc::detail {

/// A = L Lᵀ of a symmetric D × D matrix, and x ← L⁻¹x, x ← A⁻¹x for D-row blocks. Eigen's
/// LLT, except for D ≤ small_dim_max: there its blocked triangular solve packs its operands
/// as a GEMM would, which costs more than the few multiply–adds (as in multiply_into), so
/// plain loops factor and solve. Sized at construction; compute() and the solves do not
/// allocate.
template <typename Scalar>
class CholeskyTpl {
 public:
  using Matrix = MatrixX<Scalar>;

  explicit CholeskyTpl(Index dim)
      : small_(dim <= small_dim_max), l_(Matrix::Zero(dim, dim)), llt_(small_ ? 0 : dim) {}

  /// Factors the lower triangle of `a`. \returns false unless a is positive definite (a NaN
  /// pivot included).
  bool compute(const Matrix& a) {
    if (!small_) {
      llt_.compute(a);
      return llt_.info() == Eigen::Success;
    }
    using std::sqrt;
    const Index n = a.rows();
    for (Index j = 0; j < n; ++j) {
      Scalar pivot = a(j, j);
      for (Index k = 0; k < j; ++k) pivot -= l_(j, k) * l_(j, k);
      if (!(value_of(pivot) > 0)) return false;
      l_(j, j) = sqrt(pivot);
      for (Index i = j + 1; i < n; ++i) {
        Scalar s = a(i, j);
        for (Index k = 0; k < j; ++k) s -= l_(i, k) * l_(j, k);
        l_(i, j) = s / l_(j, j);
      }
    }
    return true;
  }

  /// L in the lower triangle, column-major (the upper triangle is not L's).
  const Matrix& lower() const { return small_ ? l_ : llt_.matrixLLT(); }

  /// Σ log L(d, d) = ½ log det A.
  Scalar half_log_det() const {
    using std::log;
    const auto& l = small_ ? l_ : llt_.matrixLLT();
    Scalar sum = log(l(0, 0));
    for (Index d = 1; d < l.rows(); ++d) sum += log(l(d, d));
    return sum;
  }

  /// x ← L⁻¹x, column by column.
  template <typename X>
  void solve_lower_in_place(X&& x) const {
    if (!small_) {
      llt_.matrixL().solveInPlace(x);
      return;
    }
    const Index n = l_.rows();
    for (Index c = 0; c < x.cols(); ++c)
      for (Index r = 0; r < n; ++r) {
        Scalar s = x(r, c);
        for (Index k = 0; k < r; ++k) s -= l_(r, k) * x(k, c);
        x(r, c) = s / l_(r, r);
      }
  }

  /// x ← A⁻¹x = L⁻ᵀL⁻¹x, column by column.
  template <typename X>
  void solve_in_place(X&& x) const {
    if (!small_) {
      llt_.solveInPlace(x);
      return;
    }
    solve_lower_in_place(x);
    const Index n = l_.rows();
    for (Index c = 0; c < x.cols(); ++c)
      for (Index r = n - 1; r >= 0; --r) {
        Scalar s = x(r, c);
        for (Index k = r + 1; k < n; ++k) s -= l_(k, r) * x(k, c);
        x(r, c) = s / l_(r, r);
      }
  }

 private:
  bool small_;
  Matrix l_;  // the factor for D ≤ small_dim_max
  Eigen::LLT<Matrix> llt_;
};

}  // namespace gpmpc::detail
