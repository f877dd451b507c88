/// \file
/// The vectorised exponential of the exact-moment kernel, eq. (10f): the hottest loop of the
/// exact moments (one exp per entry of every Qi,j, ~55 000 per QArm-sized evaluation).
#pragma once

#include <Eigen/Core>
#include <cmath>

#if defined(__SSE2__) && !defined(__AVX__)
#include <emmintrin.h>
#define GPMPC_SSE2_EXP 1
#else
#define GPMPC_SSE2_EXP 0
#endif

#include "gpmpc/fwd.hpp"

namespace gpmpc::detail {

#if GPMPC_SSE2_EXP
/// exp of two doubles with SSE2 only (the x86-64 baseline): Cody–Waite reduction
/// x = k ln2 + r, |r| ≤ ln2/2, with k rounded by the 1.5·2⁵² trick so that 2^k is built with
/// 64-bit integer adds and shifts (SSE2 has no double → int64 conversion, which is why
/// Eigen's generic pexp is slow here), and the degree-12 Taylor polynomial of e^r evaluated
/// by Estrin's scheme (short dependency chains). Relative error ≤ 2.2 ε on [−708, 709].
/// Inputs are clamped to that range (below: e^−708 ≈ 3e−308 instead of a subnormal or 0);
/// NaN is not propagated. The callers pass finite exponents bounded above by log(σi²σj²).
inline __m128d exp_sse2(__m128d x) {
  const __m128d magic = _mm_set1_pd(6755399441055744.0);  // 1.5 · 2⁵²
  const __m128d xc = _mm_min_pd(_mm_max_pd(x, _mm_set1_pd(-708.0)), _mm_set1_pd(709.0));
  const __m128d t = _mm_add_pd(_mm_mul_pd(xc, _mm_set1_pd(1.4426950408889634074)), magic);
  const __m128d k = _mm_sub_pd(t, magic);  // round(x / ln2), exactly
  // bits(t) − bits(magic) = k; 2^k has the biased exponent k + 1023.
  const __m128i two_k = _mm_slli_epi64(
      _mm_add_epi64(_mm_castpd_si128(t), _mm_set1_epi64x(1023 - 0x4338000000000000LL)), 52);
  __m128d r = _mm_sub_pd(xc, _mm_mul_pd(k, _mm_set1_pd(6.93147180369123816490e-01)));
  r = _mm_sub_pd(r, _mm_mul_pd(k, _mm_set1_pd(1.90821492927058770002e-10)));
  const __m128d r2 = _mm_mul_pd(r, r), r4 = _mm_mul_pd(r2, r2), r8 = _mm_mul_pd(r4, r4);
  auto ma = [](__m128d a, __m128d b, __m128d c) { return _mm_add_pd(_mm_mul_pd(a, b), c); };
  auto c = [](double v) { return _mm_set1_pd(v); };
  const __m128d p01 = ma(r, c(1.0), c(1.0));
  const __m128d p23 = ma(r, c(1.0 / 6), c(1.0 / 2));
  const __m128d p45 = ma(r, c(1.0 / 120), c(1.0 / 24));
  const __m128d p67 = ma(r, c(1.0 / 5040), c(1.0 / 720));
  const __m128d p89 = ma(r, c(1.0 / 362880), c(1.0 / 40320));
  const __m128d p1011 = ma(r, c(1.0 / 39916800), c(1.0 / 3628800));
  const __m128d p0_3 = ma(r2, p23, p01);
  const __m128d p4_7 = ma(r2, p67, p45);
  const __m128d p8_11 = ma(r2, p1011, p89);
  const __m128d p8_12 = ma(r4, c(1.0 / 479001600), p8_11);
  const __m128d p0_7 = ma(r4, p4_7, p0_3);
  return _mm_mul_pd(ma(r8, p8_12, p0_7), _mm_castsi128_pd(two_k));
}
#endif

/// e[i] ← exp(e[i] + row[i] + c) for 0 ≤ i < n: one fused pass (the row and column terms of
/// (10f) are added inside the exponent, so nothing overflows). Does not allocate.
/// With the x86-64 baseline (SSE2, no AVX) an SSE2 kernel, else Eigen's vectorised exp
/// (AVX2/AVX-512 builds, where it is fast) on contiguous data.
inline void exp_of_sum_inplace(double* e, const double* row, double c, Index n) {
#if GPMPC_SSE2_EXP
  const __m128d cc = _mm_set1_pd(c);
  Index i = 0;
  for (; i + 4 <= n; i += 4) {  // two independent vectors per iteration for ILP
    const __m128d a = exp_sse2(_mm_add_pd(_mm_add_pd(_mm_loadu_pd(e + i), _mm_loadu_pd(row + i)), cc));
    const __m128d b =
        exp_sse2(_mm_add_pd(_mm_add_pd(_mm_loadu_pd(e + i + 2), _mm_loadu_pd(row + i + 2)), cc));
    _mm_storeu_pd(e + i, a);
    _mm_storeu_pd(e + i + 2, b);
  }
  for (; i < n; ++i) {
    const double x = e[i] + row[i] + c;
    e[i] = std::exp(x < -708.0 ? -708.0 : x);  // the same clamp as the vector lanes
  }
#else
  Eigen::Map<Eigen::ArrayXd> m(e, n);
  m = (m + Eigen::Map<const Eigen::ArrayXd>(row, n) + c).exp();
#endif
}

}  // namespace gpmpc::detail
