/// \file
/// The vectorised exponentials of the exact-moment kernel, eq. (10a,f): exp for qi of (10a),
/// and e^x − 1 for every entry of Ci,j = Qi,j − qi qjᵀ, the hottest loop of the exact moments
/// (~55 000 per QArm-sized evaluation, ~500 per Van der Pol-sized one, where the call count
/// matters as much as the throughput).
#pragma once

#include <Eigen/Core>
#include <cmath>

#include "gpmpc/fwd.hpp"
#include "gpmpc/moments/simd_path.hpp"

#if GPMPC_X86_SIMD
#include <immintrin.h>
#endif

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
// The kernels use Cody–Waite reduction x = k ln2 + r, |r| ≤ ln2/2, with k rounded by the
// 1.5·2⁵² trick so that 2^k is built with 64-bit integer adds and shifts (SSE2 has no
// double → int64 conversion, which is why Eigen's generic pexp is slow there), and the
// degree-12 Taylor polynomial of e^r by Estrin's scheme (short dependency chains). Relative
// error ≤ 2.2 ε on [kExpLowest, kExpHighest]; tests/moments_test.cpp checks each kernel.
inline constexpr double kExpMagic = 6755399441055744.0;             // 1.5 · 2⁵²
inline constexpr long long kExpBias = 1023 - 0x4338000000000000LL;  // bits(magic) → 2^k
inline constexpr double kLog2e = 1.4426950408889634074;
inline constexpr double kLn2High = 6.93147180369123816490e-01;
inline constexpr double kLn2Low = 1.90821492927058770002e-10;

/// exp of two doubles with SSE2 only (the x86-64 baseline).
inline __m128d exp_sse2(__m128d x) {
  const __m128d magic = _mm_set1_pd(kExpMagic);
  const __m128d xc = _mm_min_pd(_mm_max_pd(x, _mm_set1_pd(kExpLowest)), _mm_set1_pd(kExpHighest));
  const __m128d t = _mm_add_pd(_mm_mul_pd(xc, _mm_set1_pd(kLog2e)), magic);
  const __m128d k = _mm_sub_pd(t, magic);  // round(x / ln2), exactly
  // bits(t) − bits(magic) = k; 2^k has the biased exponent k + 1023.
  const __m128i two_k =
      _mm_slli_epi64(_mm_add_epi64(_mm_castpd_si128(t), _mm_set1_epi64x(kExpBias)), 52);
  __m128d r = _mm_sub_pd(xc, _mm_mul_pd(k, _mm_set1_pd(kLn2High)));
  r = _mm_sub_pd(r, _mm_mul_pd(k, _mm_set1_pd(kLn2Low)));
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

/// e^x − 1 of two doubles with SSE2: the reduction of exp_sse2, then
/// 2^k (e^r − 1) + (2^k − 1) with e^r − 1 = r + r²P(r) summed without its leading 1, so
/// that a small x keeps its relative accuracy (≤ 3 ε; exact 0 at 0). Clamped to
/// [kExpLowest, kExpm1Highest].
inline __m128d expm1_sse2(__m128d x) {
  const __m128d magic = _mm_set1_pd(kExpMagic);
  const __m128d xc = _mm_min_pd(_mm_max_pd(x, _mm_set1_pd(kExpLowest)), _mm_set1_pd(kExpm1Highest));
  const __m128d t = _mm_add_pd(_mm_mul_pd(xc, _mm_set1_pd(kLog2e)), magic);
  const __m128d k = _mm_sub_pd(t, magic);
  const __m128d two_k = _mm_castsi128_pd(
      _mm_slli_epi64(_mm_add_epi64(_mm_castpd_si128(t), _mm_set1_epi64x(kExpBias)), 52));
  __m128d r = _mm_sub_pd(xc, _mm_mul_pd(k, _mm_set1_pd(kLn2High)));
  r = _mm_sub_pd(r, _mm_mul_pd(k, _mm_set1_pd(kLn2Low)));
  const __m128d r2 = _mm_mul_pd(r, r), r4 = _mm_mul_pd(r2, r2), r8 = _mm_mul_pd(r4, r4);
  auto ma = [](__m128d a, __m128d b, __m128d c) { return _mm_add_pd(_mm_mul_pd(a, b), c); };
  auto c = [](double v) { return _mm_set1_pd(v); };
  // P(r) = Σ_{n=0..10} r^n / (n + 2)!
  const __m128d p01 = ma(r, c(1.0 / 6), c(1.0 / 2));
  const __m128d p23 = ma(r, c(1.0 / 120), c(1.0 / 24));
  const __m128d p45 = ma(r, c(1.0 / 5040), c(1.0 / 720));
  const __m128d p67 = ma(r, c(1.0 / 362880), c(1.0 / 40320));
  const __m128d p89 = ma(r, c(1.0 / 39916800), c(1.0 / 3628800));
  const __m128d p0_3 = ma(r2, p23, p01);
  const __m128d p4_7 = ma(r2, p67, p45);
  const __m128d p8_10 = ma(r2, c(1.0 / 479001600), p89);
  const __m128d p = ma(r8, p8_10, ma(r4, p4_7, p0_3));
  const __m128d em1_r = ma(r2, p, r);  // e^r − 1
  return ma(two_k, em1_r, _mm_sub_pd(two_k, c(1.0)));
}

/// exp_sse2, or expm1_sse2 if Minus1.
template <bool Minus1>
inline __m128d exp_or_expm1_sse2(__m128d x) {
  if constexpr (Minus1)
    return expm1_sse2(x);
  else
    return exp_sse2(x);
}

/// e[i] ← exp(e[i] + row[i] + c) (without row[i] if !WithRow; e^x − 1 if Minus1), SSE2. The
/// last n mod 2 entries go through a padded lane pair rather than libm.
template <bool WithRow, bool Minus1 = false>
inline void exp_of_sum_sse2(double* e, const double* row, double c, Index n) {
  const __m128d cc = _mm_set1_pd(c);
  auto arg = [&](Index i) {
    // (e + row) + c, in this order everywhere (also in the tails).
    if constexpr (WithRow)
      return _mm_add_pd(_mm_add_pd(_mm_loadu_pd(e + i), _mm_loadu_pd(row + i)), cc);
    else
      return _mm_add_pd(_mm_loadu_pd(e + i), cc);
  };
  auto f = [](__m128d x) { return exp_or_expm1_sse2<Minus1>(x); };
  Index i = 0;
  for (; i + 4 <= n; i += 4) {  // two independent vectors per iteration for ILP
    const __m128d a = f(arg(i)), b = f(arg(i + 2));
    _mm_storeu_pd(e + i, a);
    _mm_storeu_pd(e + i + 2, b);
  }
  for (; i + 2 <= n; i += 2) _mm_storeu_pd(e + i, f(arg(i)));
  if (i < n) e[i] = _mm_cvtsd_f64(f(_mm_set1_pd(e[i] + (WithRow ? row[i] : 0.0) + c)));
}

GPMPC_SIMD_KERNELS_BEGIN

/// exp of four doubles with AVX2 and FMA: the same algorithm on twice the lanes, with fused
/// multiply–adds.
GPMPC_AVX2_FMA inline __m256d exp_avx2(__m256d x) {
  const __m256d magic = _mm256_set1_pd(kExpMagic);
  const __m256d xc =
      _mm256_min_pd(_mm256_max_pd(x, _mm256_set1_pd(kExpLowest)), _mm256_set1_pd(kExpHighest));
  const __m256d t = _mm256_fmadd_pd(xc, _mm256_set1_pd(kLog2e), magic);
  const __m256d k = _mm256_sub_pd(t, magic);
  const __m256i two_k =
      _mm256_slli_epi64(_mm256_add_epi64(_mm256_castpd_si256(t), _mm256_set1_epi64x(kExpBias)), 52);
  __m256d r = _mm256_fnmadd_pd(k, _mm256_set1_pd(kLn2High), xc);
  r = _mm256_fnmadd_pd(k, _mm256_set1_pd(kLn2Low), r);
  const __m256d r2 = _mm256_mul_pd(r, r), r4 = _mm256_mul_pd(r2, r2), r8 = _mm256_mul_pd(r4, r4);
  const __m256d p01 = _mm256_add_pd(r, _mm256_set1_pd(1.0));
  const __m256d p23 = _mm256_fmadd_pd(r, _mm256_set1_pd(1.0 / 6), _mm256_set1_pd(1.0 / 2));
  const __m256d p45 = _mm256_fmadd_pd(r, _mm256_set1_pd(1.0 / 120), _mm256_set1_pd(1.0 / 24));
  const __m256d p67 = _mm256_fmadd_pd(r, _mm256_set1_pd(1.0 / 5040), _mm256_set1_pd(1.0 / 720));
  const __m256d p89 = _mm256_fmadd_pd(r, _mm256_set1_pd(1.0 / 362880), _mm256_set1_pd(1.0 / 40320));
  const __m256d p1011 =
      _mm256_fmadd_pd(r, _mm256_set1_pd(1.0 / 39916800), _mm256_set1_pd(1.0 / 3628800));
  const __m256d p0_3 = _mm256_fmadd_pd(r2, p23, p01);
  const __m256d p4_7 = _mm256_fmadd_pd(r2, p67, p45);
  const __m256d p8_11 = _mm256_fmadd_pd(r2, p1011, p89);
  const __m256d p8_12 = _mm256_fmadd_pd(r4, _mm256_set1_pd(1.0 / 479001600), p8_11);
  const __m256d p0_7 = _mm256_fmadd_pd(r4, p4_7, p0_3);
  return _mm256_mul_pd(_mm256_fmadd_pd(r8, p8_12, p0_7), _mm256_castsi256_pd(two_k));
}

/// e^x − 1 of four doubles with AVX2 and FMA (the algorithm of expm1_sse2).
GPMPC_AVX2_FMA inline __m256d expm1_avx2(__m256d x) {
  const __m256d magic = _mm256_set1_pd(kExpMagic);
  const __m256d xc =
      _mm256_min_pd(_mm256_max_pd(x, _mm256_set1_pd(kExpLowest)), _mm256_set1_pd(kExpm1Highest));
  const __m256d t = _mm256_fmadd_pd(xc, _mm256_set1_pd(kLog2e), magic);
  const __m256d k = _mm256_sub_pd(t, magic);
  const __m256d two_k = _mm256_castsi256_pd(_mm256_slli_epi64(
      _mm256_add_epi64(_mm256_castpd_si256(t), _mm256_set1_epi64x(kExpBias)), 52));
  __m256d r = _mm256_fnmadd_pd(k, _mm256_set1_pd(kLn2High), xc);
  r = _mm256_fnmadd_pd(k, _mm256_set1_pd(kLn2Low), r);
  const __m256d r2 = _mm256_mul_pd(r, r), r4 = _mm256_mul_pd(r2, r2), r8 = _mm256_mul_pd(r4, r4);
  const __m256d p01 = _mm256_fmadd_pd(r, _mm256_set1_pd(1.0 / 6), _mm256_set1_pd(1.0 / 2));
  const __m256d p23 = _mm256_fmadd_pd(r, _mm256_set1_pd(1.0 / 120), _mm256_set1_pd(1.0 / 24));
  const __m256d p45 = _mm256_fmadd_pd(r, _mm256_set1_pd(1.0 / 5040), _mm256_set1_pd(1.0 / 720));
  const __m256d p67 = _mm256_fmadd_pd(r, _mm256_set1_pd(1.0 / 362880), _mm256_set1_pd(1.0 / 40320));
  const __m256d p89 =
      _mm256_fmadd_pd(r, _mm256_set1_pd(1.0 / 39916800), _mm256_set1_pd(1.0 / 3628800));
  const __m256d p0_3 = _mm256_fmadd_pd(r2, p23, p01);
  const __m256d p4_7 = _mm256_fmadd_pd(r2, p67, p45);
  const __m256d p8_10 = _mm256_fmadd_pd(r2, _mm256_set1_pd(1.0 / 479001600), p89);
  const __m256d p = _mm256_fmadd_pd(r8, p8_10, _mm256_fmadd_pd(r4, p4_7, p0_3));
  const __m256d em1_r = _mm256_fmadd_pd(r2, p, r);
  return _mm256_fmadd_pd(two_k, em1_r, _mm256_sub_pd(two_k, _mm256_set1_pd(1.0)));
}

/// exp_avx2, or expm1_avx2 if Minus1.
template <bool Minus1>
GPMPC_AVX2_FMA inline __m256d exp_or_expm1_avx2(__m256d x) {
  if constexpr (Minus1)
    return expm1_avx2(x);
  else
    return exp_avx2(x);
}

/// exp(e[i..i+3] + row[i..i+3] + c) (e^x − 1 if Minus1), AVX2.
template <bool WithRow, bool Minus1>
GPMPC_AVX2_FMA inline __m256d exp_of_sum_avx2_at(const double* e, const double* row, __m256d c,
                                                 Index i) {
  const __m256d x = _mm256_loadu_pd(e + i);
  if constexpr (WithRow)
    return exp_or_expm1_avx2<Minus1>(_mm256_add_pd(_mm256_add_pd(x, _mm256_loadu_pd(row + i)), c));
  else
    return exp_or_expm1_avx2<Minus1>(_mm256_add_pd(x, c));
}

/// e[i] ← exp(e[i] + row[i] + c) (without row[i] if !WithRow; e^x − 1 if Minus1), AVX2 +
/// FMA; the tail through one padded vector.
template <bool WithRow, bool Minus1 = false>
GPMPC_AVX2_FMA inline void exp_of_sum_avx2(double* e, const double* row, double c, Index n) {
  const __m256d cc = _mm256_set1_pd(c);
  Index i = 0;
  for (; i + 8 <= n; i += 8) {  // two independent vectors per iteration for ILP
    const __m256d a = exp_of_sum_avx2_at<WithRow, Minus1>(e, row, cc, i);
    const __m256d b = exp_of_sum_avx2_at<WithRow, Minus1>(e, row, cc, i + 4);
    _mm256_storeu_pd(e + i, a);
    _mm256_storeu_pd(e + i + 4, b);
  }
  for (; i + 4 <= n; i += 4)
    _mm256_storeu_pd(e + i, exp_of_sum_avx2_at<WithRow, Minus1>(e, row, cc, i));
  if (i < n) {
    alignas(32) double x[4] = {0, 0, 0, 0};
    for (Index k = 0; k < n - i; ++k) x[k] = e[i + k] + (WithRow ? row[i + k] : 0.0) + c;
    _mm256_store_pd(x, exp_or_expm1_avx2<Minus1>(_mm256_load_pd(x)));
    for (Index k = 0; k < n - i; ++k) e[i + k] = x[k];
  }
}

/// exp of eight doubles with AVX-512F: the same reduction and polynomial, with k rounded by
/// roundscale and 2^k applied by scalef (no integer exponent arithmetic).
GPMPC_AVX512 inline __m512d exp_avx512(__m512d x) {
  const __m512d xc =
      _mm512_min_pd(_mm512_max_pd(x, _mm512_set1_pd(kExpLowest)), _mm512_set1_pd(kExpHighest));
  const __m512d k = _mm512_roundscale_pd(_mm512_mul_pd(xc, _mm512_set1_pd(kLog2e)),
                                         _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512d r = _mm512_fnmadd_pd(k, _mm512_set1_pd(kLn2High), xc);
  r = _mm512_fnmadd_pd(k, _mm512_set1_pd(kLn2Low), r);
  const __m512d r2 = _mm512_mul_pd(r, r), r4 = _mm512_mul_pd(r2, r2), r8 = _mm512_mul_pd(r4, r4);
  const __m512d p01 = _mm512_add_pd(r, _mm512_set1_pd(1.0));
  const __m512d p23 = _mm512_fmadd_pd(r, _mm512_set1_pd(1.0 / 6), _mm512_set1_pd(1.0 / 2));
  const __m512d p45 = _mm512_fmadd_pd(r, _mm512_set1_pd(1.0 / 120), _mm512_set1_pd(1.0 / 24));
  const __m512d p67 = _mm512_fmadd_pd(r, _mm512_set1_pd(1.0 / 5040), _mm512_set1_pd(1.0 / 720));
  const __m512d p89 = _mm512_fmadd_pd(r, _mm512_set1_pd(1.0 / 362880), _mm512_set1_pd(1.0 / 40320));
  const __m512d p1011 =
      _mm512_fmadd_pd(r, _mm512_set1_pd(1.0 / 39916800), _mm512_set1_pd(1.0 / 3628800));
  const __m512d p0_3 = _mm512_fmadd_pd(r2, p23, p01);
  const __m512d p4_7 = _mm512_fmadd_pd(r2, p67, p45);
  const __m512d p8_11 = _mm512_fmadd_pd(r2, p1011, p89);
  const __m512d p8_12 = _mm512_fmadd_pd(r4, _mm512_set1_pd(1.0 / 479001600), p8_11);
  const __m512d p0_7 = _mm512_fmadd_pd(r4, p4_7, p0_3);
  return _mm512_scalef_pd(_mm512_fmadd_pd(r8, p8_12, p0_7), k);
}

/// e^x − 1 of eight doubles with AVX-512F (the algorithm of expm1_sse2; 2^k by scalef).
GPMPC_AVX512 inline __m512d expm1_avx512(__m512d x) {
  const __m512d xc =
      _mm512_min_pd(_mm512_max_pd(x, _mm512_set1_pd(kExpLowest)), _mm512_set1_pd(kExpm1Highest));
  const __m512d k = _mm512_roundscale_pd(_mm512_mul_pd(xc, _mm512_set1_pd(kLog2e)),
                                         _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512d r = _mm512_fnmadd_pd(k, _mm512_set1_pd(kLn2High), xc);
  r = _mm512_fnmadd_pd(k, _mm512_set1_pd(kLn2Low), r);
  const __m512d r2 = _mm512_mul_pd(r, r), r4 = _mm512_mul_pd(r2, r2), r8 = _mm512_mul_pd(r4, r4);
  const __m512d p01 = _mm512_fmadd_pd(r, _mm512_set1_pd(1.0 / 6), _mm512_set1_pd(1.0 / 2));
  const __m512d p23 = _mm512_fmadd_pd(r, _mm512_set1_pd(1.0 / 120), _mm512_set1_pd(1.0 / 24));
  const __m512d p45 = _mm512_fmadd_pd(r, _mm512_set1_pd(1.0 / 5040), _mm512_set1_pd(1.0 / 720));
  const __m512d p67 = _mm512_fmadd_pd(r, _mm512_set1_pd(1.0 / 362880), _mm512_set1_pd(1.0 / 40320));
  const __m512d p89 =
      _mm512_fmadd_pd(r, _mm512_set1_pd(1.0 / 39916800), _mm512_set1_pd(1.0 / 3628800));
  const __m512d p0_3 = _mm512_fmadd_pd(r2, p23, p01);
  const __m512d p4_7 = _mm512_fmadd_pd(r2, p67, p45);
  const __m512d p8_10 = _mm512_fmadd_pd(r2, _mm512_set1_pd(1.0 / 479001600), p89);
  const __m512d p = _mm512_fmadd_pd(r8, p8_10, _mm512_fmadd_pd(r4, p4_7, p0_3));
  const __m512d em1_r = _mm512_fmadd_pd(r2, p, r);
  const __m512d two_k = _mm512_scalef_pd(_mm512_set1_pd(1.0), k);
  return _mm512_fmadd_pd(two_k, em1_r, _mm512_sub_pd(two_k, _mm512_set1_pd(1.0)));
}

/// exp_avx512, or expm1_avx512 if Minus1.
template <bool Minus1>
GPMPC_AVX512 inline __m512d exp_or_expm1_avx512(__m512d x) {
  if constexpr (Minus1)
    return expm1_avx512(x);
  else
    return exp_avx512(x);
}

/// exp(e[i..i+7] + row[i..i+7] + c) (e^x − 1 if Minus1) in the lanes of mask m (garbage
/// elsewhere, never stored), AVX-512F.
template <bool WithRow, bool Minus1>
GPMPC_AVX512 inline __m512d exp_of_sum_avx512_at(const double* e, const double* row, __m512d c,
                                                 __mmask8 m, Index i) {
  const __m512d x = _mm512_maskz_loadu_pd(m, e + i);
  if constexpr (WithRow)
    return exp_or_expm1_avx512<Minus1>(
        _mm512_add_pd(_mm512_add_pd(x, _mm512_maskz_loadu_pd(m, row + i)), c));
  else
    return exp_or_expm1_avx512<Minus1>(_mm512_add_pd(x, c));
}

/// e[i] ← exp(e[i] + row[i] + c) (without row[i] if !WithRow; e^x − 1 if Minus1), AVX-512F;
/// the tail by one masked vector.
template <bool WithRow, bool Minus1 = false>
GPMPC_AVX512 inline void exp_of_sum_avx512(double* e, const double* row, double c, Index n) {
  const __m512d cc = _mm512_set1_pd(c);
  const __mmask8 all = 0xFF;
  Index i = 0;
  for (; i + 16 <= n; i += 16) {  // two independent vectors per iteration for ILP
    const __m512d a = exp_of_sum_avx512_at<WithRow, Minus1>(e, row, cc, all, i);
    const __m512d b = exp_of_sum_avx512_at<WithRow, Minus1>(e, row, cc, all, i + 8);
    _mm512_storeu_pd(e + i, a);
    _mm512_storeu_pd(e + i + 8, b);
  }
  for (; i < n; i += 8) {
    const __mmask8 m = n - i >= 8 ? all : static_cast<__mmask8>((1u << (n - i)) - 1);
    _mm512_mask_storeu_pd(e + i, m, exp_of_sum_avx512_at<WithRow, Minus1>(e, row, cc, m, i));
  }
}

GPMPC_SIMD_KERNELS_END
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
      return exp_of_sum_avx512<true>(e, row, c, n);
    case SimdPath::avx2:
      return exp_of_sum_avx2<true>(e, row, c, n);
    case SimdPath::baseline:
      break;
  }
  exp_of_sum_sse2<true>(e, row, c, n);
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
      return exp_of_sum_avx512<true, true>(e, row, c, n);
    case SimdPath::avx2:
      return exp_of_sum_avx2<true, true>(e, row, c, n);
    case SimdPath::baseline:
      break;
  }
  exp_of_sum_sse2<true, true>(e, row, c, n);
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
      return exp_of_sum_avx512<false, true>(e, nullptr, c, n);
    case SimdPath::avx2:
      return exp_of_sum_avx2<false, true>(e, nullptr, c, n);
    case SimdPath::baseline:
      break;
  }
  exp_of_sum_sse2<false, true>(e, nullptr, c, n);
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
      return exp_of_sum_avx512<false>(e, nullptr, c, n);
    case SimdPath::avx2:
      return exp_of_sum_avx2<false>(e, nullptr, c, n);
    case SimdPath::baseline:
      break;
  }
  exp_of_sum_sse2<false>(e, nullptr, c, n);
#else
  (void)path;
  Eigen::Map<Eigen::ArrayXd> m(e, n);
  m = (m + c).max(kExpLowest).min(kExpHighest).exp();
#endif
}

}  // namespace gpmpc::detail
