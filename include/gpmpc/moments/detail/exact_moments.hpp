/// \file
/// Exact moment matching for the SE kernel at Σw ≠ 0, eq. (10a)–(10h), by scalar type: the
/// fast path for double (fast_exact_moments.hpp), the reference path for the scalars of
/// automatic differentiation (reference_exact_moments.hpp). Both evaluate the formula of
/// exact_moment_terms.hpp behind one interface (MomentEvaluatorTpl).
#pragma once

#include <type_traits>

#include "gpmpc/moments/detail/fast_exact_moments.hpp"
#include "gpmpc/moments/detail/reference_exact_moments.hpp"

namespace gpmpc::detail {

/// FastExactMoments for double, ReferenceExactMomentsTpl<Scalar> otherwise.
template <typename Scalar>
using ExactMomentsTpl = std::conditional_t<std::is_same_v<Scalar, double>, FastExactMoments,
                                           ReferenceExactMomentsTpl<Scalar>>;

}  // namespace gpmpc::detail
