/// \file
/// The vector types the exact moments' kernels are written over (vector_exp_kernels.inc,
/// panel_kernels.inc), one per x86-64 instruction set: `sse2::Simd` (two lanes, the baseline),
/// `avx2::Simd` (four lanes, fused multiply–adds) and `avx512::Simd` (eight). Each maps the
/// kernels' operations onto that set's intrinsics one to one, so a kernel written once computes,
/// lane for lane, what a kernel written in the intrinsics would; the kernels are compiled once
/// per set by including them in its namespace between GPMPC_<SET>_REGION_BEGIN and
/// GPMPC_TARGET_REGION_END (target regions, whatever the build's -march).
#pragma once

#include "gpmpc/fwd.hpp"
#include "gpmpc/moments/simd_path.hpp"

#if GPMPC_X86_SIMD
#include <immintrin.h>

#define GPMPC_SIMD_INLINE inline __attribute__((always_inline))

namespace gpmpc::detail {

// The exponentials' Cody–Waite reduction x = k ln2 + r, |r| ≤ ln2/2 (vector_exp.hpp).
inline constexpr double kExpMagic = 6755399441055744.0;             // 1.5 · 2⁵²
inline constexpr long long kExpBias = 1023 - 0x4338000000000000LL;  // bits(magic) → 2^k
inline constexpr double kLog2e = 1.4426950408889634074;
inline constexpr double kLn2High = 6.93147180369123816490e-01;
inline constexpr double kLn2Low = 1.90821492927058770002e-10;

namespace sse2 {
/// SSE2, two lanes; a·b + c is not fused (SSE2 has no FMA).
struct Simd {
  using V = __m128d;
  static constexpr Index lanes = 2;
  /// 2^k of round_log2e() as a vector.
  struct Pow2 {
    V value;
  };
  static GPMPC_SIMD_INLINE V set1(double x) { return _mm_set1_pd(x); }
  static GPMPC_SIMD_INLINE V zero() { return _mm_setzero_pd(); }
  static GPMPC_SIMD_INLINE V loadu(const double* p) { return _mm_loadu_pd(p); }
  static GPMPC_SIMD_INLINE void storeu(double* p, V v) { _mm_storeu_pd(p, v); }
  /// p[0..count) into the first lanes, 0 in the others (0 < count < lanes).
  static GPMPC_SIMD_INLINE V load_partial(const double* p, Index count) {
    double x[lanes] = {};
    for (Index k = 0; k < count; ++k) x[k] = p[k];
    return loadu(x);
  }
  /// The first count lanes of v into p[0..count) (0 < count < lanes).
  static GPMPC_SIMD_INLINE void store_partial(double* p, V v, Index count) {
    double x[lanes];
    storeu(x, v);
    for (Index k = 0; k < count; ++k) p[k] = x[k];
  }
  static GPMPC_SIMD_INLINE V add(V a, V b) { return _mm_add_pd(a, b); }
  static GPMPC_SIMD_INLINE V sub(V a, V b) { return _mm_sub_pd(a, b); }
  static GPMPC_SIMD_INLINE V mul(V a, V b) { return _mm_mul_pd(a, b); }
  static GPMPC_SIMD_INLINE V min(V a, V b) { return _mm_min_pd(a, b); }
  static GPMPC_SIMD_INLINE V max(V a, V b) { return _mm_max_pd(a, b); }
  /// a·b + c
  static GPMPC_SIMD_INLINE V madd(V a, V b, V c) { return _mm_add_pd(_mm_mul_pd(a, b), c); }
  /// c − a·b
  static GPMPC_SIMD_INLINE V nmadd(V a, V b, V c) { return _mm_sub_pd(c, _mm_mul_pd(a, b)); }
  /// k = round(x·log2 e), exactly, by the 1.5·2⁵² trick, and 2^k by 64-bit integer adds and
  /// shifts into `pow2` (SSE2 has no double → int64 conversion).
  static GPMPC_SIMD_INLINE V round_log2e(V x, Pow2& pow2) {
    const V t = madd(x, set1(kLog2e), set1(kExpMagic));
    pow2.value = _mm_castsi128_pd(
        _mm_slli_epi64(_mm_add_epi64(_mm_castpd_si128(t), _mm_set1_epi64x(kExpBias)), 52));
    return sub(t, set1(kExpMagic));
  }
  /// x·2^k
  static GPMPC_SIMD_INLINE V scale(V x, const Pow2& pow2) { return mul(x, pow2.value); }
  /// 2^k
  static GPMPC_SIMD_INLINE V power(const Pow2& pow2) { return pow2.value; }
};
}  // namespace sse2

GPMPC_AVX2_REGION_BEGIN
namespace avx2 {
/// AVX2 + FMA, four lanes.
struct Simd {
  using V = __m256d;
  static constexpr Index lanes = 4;
  /// 2^k of round_log2e() as a vector.
  struct Pow2 {
    V value;
  };
  static GPMPC_SIMD_INLINE V set1(double x) { return _mm256_set1_pd(x); }
  static GPMPC_SIMD_INLINE V zero() { return _mm256_setzero_pd(); }
  static GPMPC_SIMD_INLINE V loadu(const double* p) { return _mm256_loadu_pd(p); }
  static GPMPC_SIMD_INLINE void storeu(double* p, V v) { _mm256_storeu_pd(p, v); }
  /// p[0..count) into the first lanes, 0 in the others (0 < count < lanes).
  static GPMPC_SIMD_INLINE V load_partial(const double* p, Index count) {
    double x[lanes] = {};
    for (Index k = 0; k < count; ++k) x[k] = p[k];
    return loadu(x);
  }
  /// The first count lanes of v into p[0..count) (0 < count < lanes).
  static GPMPC_SIMD_INLINE void store_partial(double* p, V v, Index count) {
    double x[lanes];
    storeu(x, v);
    for (Index k = 0; k < count; ++k) p[k] = x[k];
  }
  static GPMPC_SIMD_INLINE V add(V a, V b) { return _mm256_add_pd(a, b); }
  static GPMPC_SIMD_INLINE V sub(V a, V b) { return _mm256_sub_pd(a, b); }
  static GPMPC_SIMD_INLINE V mul(V a, V b) { return _mm256_mul_pd(a, b); }
  static GPMPC_SIMD_INLINE V min(V a, V b) { return _mm256_min_pd(a, b); }
  static GPMPC_SIMD_INLINE V max(V a, V b) { return _mm256_max_pd(a, b); }
  /// a·b + c, fused
  static GPMPC_SIMD_INLINE V madd(V a, V b, V c) { return _mm256_fmadd_pd(a, b, c); }
  /// c − a·b, fused
  static GPMPC_SIMD_INLINE V nmadd(V a, V b, V c) { return _mm256_fnmadd_pd(a, b, c); }
  /// k = round(x·log2 e) and 2^k, as sse2::Simd::round_log2e().
  static GPMPC_SIMD_INLINE V round_log2e(V x, Pow2& pow2) {
    const V t = madd(x, set1(kLog2e), set1(kExpMagic));
    pow2.value = _mm256_castsi256_pd(_mm256_slli_epi64(
        _mm256_add_epi64(_mm256_castpd_si256(t), _mm256_set1_epi64x(kExpBias)), 52));
    return sub(t, set1(kExpMagic));
  }
  /// x·2^k
  static GPMPC_SIMD_INLINE V scale(V x, const Pow2& pow2) { return mul(x, pow2.value); }
  /// 2^k
  static GPMPC_SIMD_INLINE V power(const Pow2& pow2) { return pow2.value; }
  /// The sum of the lanes: (v0 + v2) + (v1 + v3).
  static GPMPC_SIMD_INLINE double reduce_add(V v) {
    const __m128d s = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd(v, 1));
    return _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)));
  }
  /// The rows r..r+3 of n that hold a row (rows_at()), for load_rows().
  struct Rows {
    Index r, n;
  };
  static GPMPC_SIMD_INLINE Rows rows_at(Index r, Index n) { return {r, n}; }
  /// column[r..r+3], the entries at or beyond n read as 0 (and not read).
  static GPMPC_SIMD_INLINE V load_rows(const double* column, const Rows& rows) {
    if (rows.n - rows.r >= 4) return _mm256_loadu_pd(column + rows.r);
    const __m256i lane = _mm256_set_epi64x(3, 2, 1, 0);
    const __m256i mask = _mm256_cmpgt_epi64(_mm256_set1_epi64x(rows.n - rows.r), lane);
    return _mm256_maskload_pd(column + rows.r, mask);
  }
};
}  // namespace avx2
GPMPC_TARGET_REGION_END

GPMPC_AVX512_REGION_BEGIN
namespace avx512 {
/// AVX-512F, eight lanes; k rounded by roundscale and 2^k applied by scalef (no integer
/// exponent arithmetic).
struct Simd {
  using V = __m512d;
  static constexpr Index lanes = 8;
  /// k of round_log2e(), which scalef applies.
  struct Pow2 {
    V k;
  };
  static GPMPC_SIMD_INLINE V set1(double x) { return _mm512_set1_pd(x); }
  static GPMPC_SIMD_INLINE V zero() { return _mm512_setzero_pd(); }
  static GPMPC_SIMD_INLINE V loadu(const double* p) { return _mm512_loadu_pd(p); }
  static GPMPC_SIMD_INLINE void storeu(double* p, V v) { _mm512_storeu_pd(p, v); }
  /// p[0..count) into the first lanes, 0 in the others (0 < count < lanes).
  static GPMPC_SIMD_INLINE V load_partial(const double* p, Index count) {
    return _mm512_maskz_loadu_pd(static_cast<__mmask8>((1u << count) - 1), p);
  }
  /// The first count lanes of v into p[0..count) (0 < count < lanes).
  static GPMPC_SIMD_INLINE void store_partial(double* p, V v, Index count) {
    _mm512_mask_storeu_pd(p, static_cast<__mmask8>((1u << count) - 1), v);
  }
  static GPMPC_SIMD_INLINE V add(V a, V b) { return _mm512_add_pd(a, b); }
  static GPMPC_SIMD_INLINE V sub(V a, V b) { return _mm512_sub_pd(a, b); }
  static GPMPC_SIMD_INLINE V mul(V a, V b) { return _mm512_mul_pd(a, b); }
  static GPMPC_SIMD_INLINE V min(V a, V b) { return _mm512_min_pd(a, b); }
  static GPMPC_SIMD_INLINE V max(V a, V b) { return _mm512_max_pd(a, b); }
  /// a·b + c, fused
  static GPMPC_SIMD_INLINE V madd(V a, V b, V c) { return _mm512_fmadd_pd(a, b, c); }
  /// c − a·b, fused
  static GPMPC_SIMD_INLINE V nmadd(V a, V b, V c) { return _mm512_fnmadd_pd(a, b, c); }
  /// k = round(x·log2 e).
  static GPMPC_SIMD_INLINE V round_log2e(V x, Pow2& pow2) {
    pow2.k = _mm512_roundscale_pd(_mm512_mul_pd(x, set1(kLog2e)),
                                  _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    return pow2.k;
  }
  /// x·2^k
  static GPMPC_SIMD_INLINE V scale(V x, const Pow2& pow2) { return _mm512_scalef_pd(x, pow2.k); }
  /// 2^k
  static GPMPC_SIMD_INLINE V power(const Pow2& pow2) { return _mm512_scalef_pd(set1(1.0), pow2.k); }
  /// The sum of the lanes.
  static GPMPC_SIMD_INLINE double reduce_add(V v) { return _mm512_reduce_add_pd(v); }
  /// The rows r..r+7 of n that hold a row, as a lane mask computed once per tile.
  struct Rows {
    Index r;
    __mmask8 mask;
  };
  static GPMPC_SIMD_INLINE Rows rows_at(Index r, Index n) {
    return {r, n - r >= 8 ? __mmask8(0xFF) : static_cast<__mmask8>((1u << (n - r)) - 1)};
  }
  /// column[r..r+7], the entries at or beyond n read as 0 (and not read).
  static GPMPC_SIMD_INLINE V load_rows(const double* column, const Rows& rows) {
    return _mm512_maskz_loadu_pd(rows.mask, column + rows.r);
  }
};
}  // namespace avx512
GPMPC_TARGET_REGION_END

}  // namespace gpmpc::detail

#endif  // GPMPC_X86_SIMD
