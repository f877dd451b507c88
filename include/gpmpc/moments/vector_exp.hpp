/// \file
/// The vectorised exponentials of the exact-moment kernel, eq. (10a,f): exp for qi of (10a),
/// and e^x − 1 for every entry of Ci,j = Qi,j − qi qjᵀ, the hottest loop of the exact moments
/// (~55 000 per QArm-sized evaluation, ~500 per Van der Pol-sized one, where the call count
/// matters as much as the throughput).
#pragma once

#include <Eigen/Core>
#include <cmath>

#include "gpmpc/fwd.hpp"
#include "gpmpc/moments/detail/simd_vector.hpp"
#include "gpmpc/moments/simd_path.hpp"

namespace gpmpc::detail {

/// The range the kernels clamp their arguments to: e^−708 ≈ 3e−308 instead of a subnormal or
/// 0 below, and no overflow above. NaN is not propagated: callers pass finite exponents
/// bounded above by log(σi²σj²).
inline constexpr double kExpLowest = -708.0;
inline constexpr double kExpHighest = 709.0;
/// The upper clamp of the expm1 kernels. Their callers (the exact moments' Qij − qiqjᵀ, eq.
/// (10b,c)) multiply e^r − 1 by qτqτ' ≤ σg⁴; where r > 300 that product is below σg⁴e^−300
/// (E[kτ²] ≤ σg² E[kτ]), and e^300 ≈ 2e130 leaves the products with the weights in range.
inline constexpr double kExpm1Highest = 300.0;

#if GPMPC_X86_SIMD
// The kernels of vector_exp_kernels.inc, once per instruction set: sse2::exp_of_sum at the
// x86-64 baseline, avx2:: and avx512:: in their target regions.
namespace sse2 {
#include "gpmpc/moments/detail/vector_exp_kernels.inc"
}  // namespace sse2
GPMPC_AVX2_REGION_BEGIN
namespace avx2 {
#include "gpmpc/moments/detail/vector_exp_kernels.inc"
}  // namespace avx2
GPMPC_TARGET_REGION_END
GPMPC_AVX512_REGION_BEGIN
namespace avx512 {
#include "gpmpc/moments/detail/vector_exp_kernels.inc"
}  // namespace avx512
GPMPC_TARGET_REGION_END
#endif  // GPMPC_X86_SIMD

/// e[i] ← exp(e[i] + row[i] + c) for 0 ≤ i < n: one fused pass (the row and column terms of
/// (10f) are added inside the exponent, so nothing overflows), arguments clamped to
/// [kExpLowest, kExpHighest]. Does not allocate. On x86-64 the kernel of `path` (which the CPU
/// must support: simd_path_supported), SSE2 for the baseline, whatever the build's -march (the
/// library ships for the x86-64 baseline); elsewhere Eigen's vectorised exp.
inline void exp_of_sum_inplace(double* e, const double* row, double c, Index n,
                               SimdPath path = widest_simd_path()) {
#if GPMPC_X86_SIMD
  switch (path) {
    case SimdPath::avx512:
      return avx512::exp_of_sum<true>(e, row, c, n);
    case SimdPath::avx2:
      return avx2::exp_of_sum<true>(e, row, c, n);
    case SimdPath::baseline:
      break;
  }
  sse2::exp_of_sum<true>(e, row, c, n);
#else
  (void)path;
  Eigen::Map<Eigen::ArrayXd> m(e, n);
  m = (m + Eigen::Map<const Eigen::ArrayXd>(row, n) + c).max(kExpLowest).min(kExpHighest).exp();
#endif
}

/// e[i] ← e^(e[i] + row[i] + c) − 1 for 0 ≤ i < n, to a few ε relative to the result also
/// where it is small (no cancellation against the 1), arguments clamped to
/// [kExpLowest, kExpm1Highest]; the kernels and dispatch of exp_of_sum_inplace.
inline void expm1_of_sum_inplace(double* e, const double* row, double c, Index n,
                                 SimdPath path = widest_simd_path()) {
#if GPMPC_X86_SIMD
  switch (path) {
    case SimdPath::avx512:
      return avx512::exp_of_sum<true, true>(e, row, c, n);
    case SimdPath::avx2:
      return avx2::exp_of_sum<true, true>(e, row, c, n);
    case SimdPath::baseline:
      break;
  }
  sse2::exp_of_sum<true, true>(e, row, c, n);
#else
  (void)path;
  Eigen::Map<Eigen::ArrayXd> m(e, n);
  m = (m + Eigen::Map<const Eigen::ArrayXd>(row, n) + c)
          .max(kExpLowest)
          .min(kExpm1Highest)
          .unaryExpr([](double x) { return std::expm1(x); });
#endif
}

/// e[i] ← e^(e[i] + c) − 1 for 0 ≤ i < n (expm1_of_sum_inplace without the row).
inline void expm1_shifted_inplace(double* e, double c, Index n,
                                  SimdPath path = widest_simd_path()) {
#if GPMPC_X86_SIMD
  switch (path) {
    case SimdPath::avx512:
      return avx512::exp_of_sum<false, true>(e, nullptr, c, n);
    case SimdPath::avx2:
      return avx2::exp_of_sum<false, true>(e, nullptr, c, n);
    case SimdPath::baseline:
      break;
  }
  sse2::exp_of_sum<false, true>(e, nullptr, c, n);
#else
  (void)path;
  Eigen::Map<Eigen::ArrayXd> m(e, n);
  m = (m + c).max(kExpLowest).min(kExpm1Highest).unaryExpr([](double x) { return std::expm1(x); });
#endif
}

/// e[i] ← exp(e[i] + c) for 0 ≤ i < n, with the same kernels and clamp as
/// exp_of_sum_inplace.
inline void exp_shifted_inplace(double* e, double c, Index n, SimdPath path = widest_simd_path()) {
#if GPMPC_X86_SIMD
  switch (path) {
    case SimdPath::avx512:
      return avx512::exp_of_sum<false>(e, nullptr, c, n);
    case SimdPath::avx2:
      return avx2::exp_of_sum<false>(e, nullptr, c, n);
    case SimdPath::baseline:
      break;
  }
  sse2::exp_of_sum<false>(e, nullptr, c, n);
#else
  (void)path;
  Eigen::Map<Eigen::ArrayXd> m(e, n);
  m = (m + c).max(kExpLowest).min(kExpHighest).exp();
#endif
}

}  // namespace gpmpc::detail
