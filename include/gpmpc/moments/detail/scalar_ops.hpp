/// \file
/// Scalar and small-product helpers shared by the paths of MomentEvaluatorTpl: tests on AD
/// scalars, an AD-safe average and the product that turns into plain loops for short inner
/// dimensions.
#pragma once

#include <algorithm>
#include <cmath>
#include <type_traits>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/fwd.hpp"

namespace gpmpc::detail {

/// Input dimensions up to which plain loops replace Eigen products and factorisations and (for
/// double on the baseline SimdPath) the flat layout of (10f) replaces the GEMM panels
/// (MomentEvaluatorTpl::small_dim_max).
inline constexpr Index small_dim_max = 4;

/// Whether a scalar is exactly zero, value and (for AD scalars, recursively) every derivative.
template <typename S>
bool is_exactly_zero(const S& s) {
  if constexpr (std::is_arithmetic_v<S>) {
    return s == S(0);
  } else {
    if (!is_exactly_zero(s.value())) return false;
    for (Index k = 0; k < s.derivatives().size(); ++k)
      if (!is_exactly_zero(s.derivatives()[k])) return false;
    return true;
  }
}

/// Whether S is a first-order automatic-differentiation scalar: not arithmetic, with double
/// derivatives (Eigen::AutoDiffScalar<Vector of double>), as opposed to a nested one.
template <typename S, typename = void>
struct is_first_order_ad : std::false_type {};
template <typename S>
struct is_first_order_ad<S, std::void_t<typename S::DerType>>
    : std::is_same<typename S::DerType::Scalar, double> {};

/// ½(a + b) in steps on plain scalars. With AD scalars, an expression mixing a constant (no
/// derivatives) and a variable inside a larger expression trips Eigen::AutoDiffScalar; plain
/// operands are made coherent automatically.
template <typename Scalar>
Scalar half_sum(const Scalar& a, const Scalar& b) {
  Scalar s = a;
  s += b;
  s *= Scalar(0.5);
  return s;
}

/// e^x − 1 for double and for (nested) automatic-differentiation scalars, whose Eigen type
/// has exp but no expm1: the value by std::expm1, the derivatives e^x · dx. Above `highest`
/// the value is that of `highest` and the derivatives are 0, as the double kernels clamp.
template <typename S>
S expm1_of(const S& x, double highest) {
  if constexpr (std::is_arithmetic_v<S>) {
    return std::expm1(std::min(x, S(highest)));
  } else {
    using std::exp;
    if (value_of(x) > highest) return S(std::expm1(highest));
    return S(expm1_of(x.value(), highest), x.derivatives() * exp(x.value()));
  }
}

/// dst = lhs · rhs. With a short inner dimension (≤ small_dim_max) Eigen's GEMM, and even its
/// lazy coefficient-wise product, spend more time dispatching than computing: plain loops there.
template <typename Dst, typename Lhs, typename Rhs>
void multiply_into(Dst& dst, const Lhs& lhs, const Rhs& rhs) {
  using Scalar = typename Dst::Scalar;
  const Index inner = lhs.cols();
  if (inner > small_dim_max) {
    dst.noalias() = lhs * rhs;
    return;
  }
  for (Index c = 0; c < rhs.cols(); ++c)
    for (Index r = 0; r < lhs.rows(); ++r) {
      Scalar sum = lhs(r, 0) * rhs(0, c);
      for (Index k = 1; k < inner; ++k) sum += lhs(r, k) * rhs(k, c);
      dst(r, c) = sum;
    }
}

}  // namespace gpmpc::detail
