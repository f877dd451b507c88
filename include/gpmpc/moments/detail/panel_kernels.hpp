/// \file
/// The SIMD kernels of the exact moments' pair reduction (10f,g) for double on x86-64, at
/// AVX2 + FMA (four lanes) and AVX-512F (eight lanes), chosen at run time (SimdPath): the
/// exponent r of each entry of Cij = Qij − qiqjᵀ, its e^r − 1 and its weighted sum are
/// computed in registers, tile by tile, with no panel stored. Eigen picks its packet width from the
/// compiler's flags, not from target attributes (and Eigen code compiled at two widths in one
/// program would break the one-definition rule), hence intrinsics under target attributes here.
#pragma once

#include <algorithm>

#include "gpmpc/fwd.hpp"
#include "gpmpc/moments/simd_path.hpp"
#include "gpmpc/moments/vector_exp.hpp"

namespace gpmpc::detail {

/// Rows of every SIMD layout below are padded to a multiple of this (the widest path's lanes).
inline constexpr Index simd_row_padding = 8;

/// n rounded up to a multiple of simd_row_padding.
constexpr Index padded_rows(Index n) {
  return (n + simd_row_padding - 1) / simd_row_padding * simd_row_padding;
}

/// A D-column matrix over one output's dictionary points in SIMD rows: entry (τ, d) at
/// data[d·stride + τ], so that consecutive points τ are consecutive lanes; rows from `size` to
/// padded_rows(size) are readable (their values only ever meet zero weights).
struct SimdRows {
  const double* data;
  Index stride;  // ≥ padded_rows(size)
  Index size;    // N
};

/// What the kernels of one output pair (i, j) read: ζi and ζj in SIMD rows, the terms row(τ)
/// (with the constant c0) and col(τ') of r(τ, τ') = log Qij(τ, τ') − log qiτ − log qjτ', and
/// cross = (Hij ζj)ᵀ in SIMD rows (entry (τ', d) = (Hij ζj)(d, τ')):
/// r = row(τ) + col(τ') + Σ_d ζi(τ, d) · cross(τ', d), and the kernels reduce
/// Cij(τ, τ') = qiτ qjτ' (e^r − 1) = Qij(τ, τ') − qiτ qjτ' (docs/method.md §3).
struct PairOperands {
  SimdRows zeta_i, zeta_j;
  const double* row;  // padded_rows(Ni)
  const double* col;  // padded_rows(Nj)
  SimdRows cross;
  Index dim;
};

#if GPMPC_X86_SIMD
GPMPC_SIMD_KERNELS_BEGIN

// ---------------------------------------------------------------------------------------------
// AVX-512F: tiles of 8 points τ (one vector) × 8 points τ'.

/// term[τ] = shift + ½ ζτᵀ F ζτ for every (padded) row τ of z, F = form (D × D, column-major,
/// symmetric): ζᵀFζ = Σ_e ζ_e (F_ee ζ_e + 2 Σ_{d<e} F_ed ζ_d), the lower triangle only.
GPMPC_AVX512 inline void half_quadratic_form_avx512(const SimdRows& z, const double* form,
                                                    Index dim, double shift, double* term) {
  for (Index r = 0; r < z.size; r += 8) {
    __m512d sum = _mm512_setzero_pd();
    for (Index e = 0; e < dim; ++e) {
      const __m512d ze = _mm512_loadu_pd(z.data + e * z.stride + r);
      __m512d below = _mm512_setzero_pd();  // Σ_{d<e} F(e, d) ζτ,d
      for (Index d = 0; d < e; ++d)
        below = _mm512_fmadd_pd(_mm512_set1_pd(form[d * dim + e]),
                                _mm512_loadu_pd(z.data + d * z.stride + r), below);
      const __m512d fz =
          _mm512_fmadd_pd(_mm512_set1_pd(form[e * dim + e]), ze, _mm512_add_pd(below, below));
      sum = _mm512_fmadd_pd(fz, ze, sum);
    }
    _mm512_storeu_pd(term + r, _mm512_fmadd_pd(sum, _mm512_set1_pd(0.5), _mm512_set1_pd(shift)));
  }
}

/// term[τ] = −½‖L⁻¹ζτ‖² for every padded row of z: L lower triangular (column-major, leading
/// dimension `ld`, the upper triangle unread), `inverse_diagonal` its diagonal's reciprocals,
/// `y` room for 8·dim doubles. Right-looking: once y_d = (L⁻¹ζ)_d is known it is taken off
/// every later row, so the D updates of a step are independent (a left-looking solve would
/// chain them).
GPMPC_AVX512 inline void whitened_half_norm_avx512(const SimdRows& z, const double* l, Index ld,
                                                   const double* inverse_diagonal, Index dim,
                                                   double* y, double* term) {
  for (Index r = 0; r < z.size; r += 8) {
    for (Index d = 0; d < dim; ++d)
      _mm512_storeu_pd(y + 8 * d, _mm512_loadu_pd(z.data + d * z.stride + r));
    __m512d norm = _mm512_setzero_pd();
    for (Index d = 0; d < dim; ++d) {
      const __m512d yd =
          _mm512_mul_pd(_mm512_loadu_pd(y + 8 * d), _mm512_set1_pd(inverse_diagonal[d]));
      norm = _mm512_fmadd_pd(yd, yd, norm);
      for (Index e = d + 1; e < dim; ++e)
        _mm512_storeu_pd(y + 8 * e, _mm512_fnmadd_pd(_mm512_set1_pd(l[d * ld + e]), yd,
                                                     _mm512_loadu_pd(y + 8 * e)));
    }
    _mm512_storeu_pd(term + r, _mm512_mul_pd(norm, _mm512_set1_pd(-0.5)));
  }
}

/// out(τ, e) = Σ_d H(e, d) z(τ, d) for every (padded) row τ: (H ζ)ᵀ in SIMD rows of `stride`.
GPMPC_AVX512 inline void form_times_rows_avx512(const SimdRows& z, const double* form, Index dim,
                                                double* out, Index stride) {
  for (Index r = 0; r < z.size; r += 8)
    for (Index e = 0; e < dim; ++e) {
      __m512d acc = _mm512_setzero_pd();
      for (Index d = 0; d < dim; ++d)
        acc = _mm512_fmadd_pd(_mm512_set1_pd(form[d * dim + e]),
                              _mm512_loadu_pd(z.data + d * z.stride + r), acc);
      _mm512_storeu_pd(out + e * stride + r, acc);
    }
}

/// q[k] = e^r − 1 of Cij(r..r+7, c + k) for k < 8: exponents, then expm1, in registers.
GPMPC_AVX512 inline void q_tile_avx512(const PairOperands& p, Index r, Index c, __m512d (&q)[8]) {
  const __m512d row = _mm512_loadu_pd(p.row + r);
  for (int k = 0; k < 8; ++k) q[k] = _mm512_add_pd(row, _mm512_set1_pd(p.col[c + k]));
  for (Index d = 0; d < p.dim; ++d) {
    const __m512d z = _mm512_loadu_pd(p.zeta_i.data + d * p.zeta_i.stride + r);
    const double* x = p.cross.data + d * p.cross.stride + c;
    for (int k = 0; k < 8; ++k) q[k] = _mm512_fmadd_pd(z, _mm512_set1_pd(x[k]), q[k]);
  }
  for (int k = 0; k < 8; ++k) q[k] = expm1_avx512(q[k]);
}

/// The lanes of a vector at row r of n rows that hold a row.
GPMPC_AVX512 inline __mmask8 row_mask_avx512(Index r, Index n) {
  return n - r >= 8 ? __mmask8(0xFF) : static_cast<__mmask8>((1u << (n - r)) - 1);
}

/// The part of sum(Cii ∘ Wi) in the columns [c_begin, c_end) of Cii (c_begin a multiple of 8),
/// W column-major with `w_stride`, q = qi zero-padded to padded_rows(Ni). Tiles on and below
/// the diagonal only: a diagonal tile (square, both triangles) counts once, a tile below it
/// twice.
GPMPC_AVX512 inline double same_output_avx512(const PairOperands& p, const double* w,
                                              Index w_stride, const double* q_i, Index c_begin,
                                              Index c_end) {
  const Index n = p.zeta_i.size;
  __m512d diagonal = _mm512_setzero_pd(), below = _mm512_setzero_pd();
  for (Index c = c_begin; c < c_end; c += 8) {
    const Index nc = std::min<Index>(8, n - c);
    __m512d q_col[8];
    for (int k = 0; k < 8; ++k) q_col[k] = _mm512_set1_pd(q_i[c + k]);
    __m512d column_sum = _mm512_setzero_pd();
    for (Index r = c; r < n; r += 8) {
      __m512d q[8];
      q_tile_avx512(p, r, c, q);
      const __mmask8 m = row_mask_avx512(r, n);
      __m512d even = _mm512_setzero_pd(), odd = _mm512_setzero_pd();
      for (int k = 0; k < 8; k += 2) {
        if (k < nc)
          even = _mm512_fmadd_pd(_mm512_mul_pd(q[k], q_col[k]),
                                 _mm512_maskz_loadu_pd(m, w + (c + k) * w_stride + r), even);
        if (k + 1 < nc)
          odd = _mm512_fmadd_pd(_mm512_mul_pd(q[k + 1], q_col[k + 1]),
                                _mm512_maskz_loadu_pd(m, w + (c + k + 1) * w_stride + r), odd);
      }
      const __m512d tile = _mm512_mul_pd(_mm512_add_pd(even, odd), _mm512_loadu_pd(q_i + r));
      if (r == c)
        diagonal = _mm512_add_pd(diagonal, tile);
      else
        column_sum = _mm512_add_pd(column_sum, tile);
    }
    below = _mm512_add_pd(below, column_sum);
  }
  return _mm512_reduce_add_pd(diagonal) + 2 * _mm512_reduce_add_pd(below);
}

/// The part of uᵀ Eij v in the columns [c_begin, c_end) of Eij = e^r − 1 (c_begin a multiple
/// of 8), with u, v zero-padded to padded_rows(Ni), padded_rows(Nj): βiᵀCijβj for u = βi ∘ qi,
/// v = βj ∘ qj.
GPMPC_AVX512 inline double cross_output_avx512(const PairOperands& p, const double* beta_i,
                                               const double* beta_j, Index c_begin, Index c_end) {
  const Index ni = p.zeta_i.size;
  __m512d total = _mm512_setzero_pd();
  for (Index c = c_begin; c < c_end; c += 8) {
    __m512d column_sum = _mm512_setzero_pd();
    for (Index r = 0; r < ni; r += 8) {
      __m512d q[8];
      q_tile_avx512(p, r, c, q);
      __m512d even = _mm512_mul_pd(q[0], _mm512_set1_pd(beta_j[c]));
      __m512d odd = _mm512_mul_pd(q[1], _mm512_set1_pd(beta_j[c + 1]));
      for (int k = 2; k < 8; k += 2) {
        even = _mm512_fmadd_pd(q[k], _mm512_set1_pd(beta_j[c + k]), even);
        odd = _mm512_fmadd_pd(q[k + 1], _mm512_set1_pd(beta_j[c + k + 1]), odd);
      }
      column_sum =
          _mm512_fmadd_pd(_mm512_add_pd(even, odd), _mm512_loadu_pd(beta_i + r), column_sum);
    }
    total = _mm512_add_pd(total, column_sum);
  }
  return _mm512_reduce_add_pd(total);
}

// ---------------------------------------------------------------------------------------------
// AVX2 + FMA: the same on tiles of 4 × 4.

GPMPC_AVX2_FMA inline double horizontal_sum_avx2(__m256d v) {
  const __m128d s = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd(v, 1));
  return _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)));
}

GPMPC_AVX2_FMA inline void half_quadratic_form_avx2(const SimdRows& z, const double* form,
                                                    Index dim, double shift, double* term) {
  for (Index r = 0; r < z.size; r += 4) {
    __m256d sum = _mm256_setzero_pd();
    for (Index e = 0; e < dim; ++e) {
      const __m256d ze = _mm256_loadu_pd(z.data + e * z.stride + r);
      __m256d below = _mm256_setzero_pd();
      for (Index d = 0; d < e; ++d)
        below = _mm256_fmadd_pd(_mm256_set1_pd(form[d * dim + e]),
                                _mm256_loadu_pd(z.data + d * z.stride + r), below);
      const __m256d fz =
          _mm256_fmadd_pd(_mm256_set1_pd(form[e * dim + e]), ze, _mm256_add_pd(below, below));
      sum = _mm256_fmadd_pd(fz, ze, sum);
    }
    _mm256_storeu_pd(term + r, _mm256_fmadd_pd(sum, _mm256_set1_pd(0.5), _mm256_set1_pd(shift)));
  }
}

GPMPC_AVX2_FMA inline void whitened_half_norm_avx2(const SimdRows& z, const double* l, Index ld,
                                                   const double* inverse_diagonal, Index dim,
                                                   double* y, double* term) {
  for (Index r = 0; r < z.size; r += 4) {
    for (Index d = 0; d < dim; ++d)
      _mm256_storeu_pd(y + 4 * d, _mm256_loadu_pd(z.data + d * z.stride + r));
    __m256d norm = _mm256_setzero_pd();
    for (Index d = 0; d < dim; ++d) {
      const __m256d yd =
          _mm256_mul_pd(_mm256_loadu_pd(y + 4 * d), _mm256_set1_pd(inverse_diagonal[d]));
      norm = _mm256_fmadd_pd(yd, yd, norm);
      for (Index e = d + 1; e < dim; ++e)
        _mm256_storeu_pd(y + 4 * e, _mm256_fnmadd_pd(_mm256_set1_pd(l[d * ld + e]), yd,
                                                     _mm256_loadu_pd(y + 4 * e)));
    }
    _mm256_storeu_pd(term + r, _mm256_mul_pd(norm, _mm256_set1_pd(-0.5)));
  }
}

GPMPC_AVX2_FMA inline void form_times_rows_avx2(const SimdRows& z, const double* form, Index dim,
                                                double* out, Index stride) {
  for (Index r = 0; r < z.size; r += 4)
    for (Index e = 0; e < dim; ++e) {
      __m256d acc = _mm256_setzero_pd();
      for (Index d = 0; d < dim; ++d)
        acc = _mm256_fmadd_pd(_mm256_set1_pd(form[d * dim + e]),
                              _mm256_loadu_pd(z.data + d * z.stride + r), acc);
      _mm256_storeu_pd(out + e * stride + r, acc);
    }
}

GPMPC_AVX2_FMA inline void q_tile_avx2(const PairOperands& p, Index r, Index c, __m256d (&q)[4]) {
  const __m256d row = _mm256_loadu_pd(p.row + r);
  for (int k = 0; k < 4; ++k) q[k] = _mm256_add_pd(row, _mm256_set1_pd(p.col[c + k]));
  for (Index d = 0; d < p.dim; ++d) {
    const __m256d z = _mm256_loadu_pd(p.zeta_i.data + d * p.zeta_i.stride + r);
    const double* x = p.cross.data + d * p.cross.stride + c;
    for (int k = 0; k < 4; ++k) q[k] = _mm256_fmadd_pd(z, _mm256_set1_pd(x[k]), q[k]);
  }
  for (int k = 0; k < 4; ++k) q[k] = expm1_avx2(q[k]);
}

/// W(r..r+3, column), the rows at or beyond n read as 0.
GPMPC_AVX2_FMA inline __m256d load_rows_avx2(const double* column, Index r, Index n) {
  if (n - r >= 4) return _mm256_loadu_pd(column + r);
  const __m256i lane = _mm256_set_epi64x(3, 2, 1, 0);
  const __m256i mask = _mm256_cmpgt_epi64(_mm256_set1_epi64x(n - r), lane);
  return _mm256_maskload_pd(column + r, mask);
}

GPMPC_AVX2_FMA inline double same_output_avx2(const PairOperands& p, const double* w,
                                              Index w_stride, const double* q_i, Index c_begin,
                                              Index c_end) {
  const Index n = p.zeta_i.size;
  __m256d diagonal = _mm256_setzero_pd(), below = _mm256_setzero_pd();
  for (Index c = c_begin; c < c_end; c += 4) {
    const Index nc = std::min<Index>(4, n - c);
    __m256d q_col[4];
    for (int k = 0; k < 4; ++k) q_col[k] = _mm256_set1_pd(q_i[c + k]);
    __m256d column_sum = _mm256_setzero_pd();
    for (Index r = c; r < n; r += 4) {
      __m256d q[4];
      q_tile_avx2(p, r, c, q);
      __m256d even = _mm256_setzero_pd(), odd = _mm256_setzero_pd();
      for (int k = 0; k < 4; k += 2) {
        if (k < nc)
          even = _mm256_fmadd_pd(_mm256_mul_pd(q[k], q_col[k]),
                                 load_rows_avx2(w + (c + k) * w_stride, r, n), even);
        if (k + 1 < nc)
          odd = _mm256_fmadd_pd(_mm256_mul_pd(q[k + 1], q_col[k + 1]),
                                load_rows_avx2(w + (c + k + 1) * w_stride, r, n), odd);
      }
      const __m256d tile = _mm256_mul_pd(_mm256_add_pd(even, odd), _mm256_loadu_pd(q_i + r));
      if (r == c)
        diagonal = _mm256_add_pd(diagonal, tile);
      else
        column_sum = _mm256_add_pd(column_sum, tile);
    }
    below = _mm256_add_pd(below, column_sum);
  }
  return horizontal_sum_avx2(diagonal) + 2 * horizontal_sum_avx2(below);
}

GPMPC_AVX2_FMA inline double cross_output_avx2(const PairOperands& p, const double* beta_i,
                                               const double* beta_j, Index c_begin, Index c_end) {
  const Index ni = p.zeta_i.size;
  __m256d total = _mm256_setzero_pd();
  for (Index c = c_begin; c < c_end; c += 4) {
    __m256d column_sum = _mm256_setzero_pd();
    for (Index r = 0; r < ni; r += 4) {
      __m256d q[4];
      q_tile_avx2(p, r, c, q);
      const __m256d even = _mm256_fmadd_pd(q[2], _mm256_set1_pd(beta_j[c + 2]),
                                           _mm256_mul_pd(q[0], _mm256_set1_pd(beta_j[c])));
      const __m256d odd = _mm256_fmadd_pd(q[3], _mm256_set1_pd(beta_j[c + 3]),
                                          _mm256_mul_pd(q[1], _mm256_set1_pd(beta_j[c + 1])));
      column_sum =
          _mm256_fmadd_pd(_mm256_add_pd(even, odd), _mm256_loadu_pd(beta_i + r), column_sum);
    }
    total = _mm256_add_pd(total, column_sum);
  }
  return horizontal_sum_avx2(total);
}

GPMPC_SIMD_KERNELS_END
#endif  // GPMPC_X86_SIMD

// ---------------------------------------------------------------------------------------------
// Dispatch on a SimdPath other than baseline (which the CPU must support).

/// term[τ] = shift + ½ ζτᵀ F ζτ for every padded row of z, F symmetric.
inline void half_quadratic_form(SimdPath path, const SimdRows& z, const double* form, Index dim,
                                double shift, double* term) {
#if GPMPC_X86_SIMD
  if (path == SimdPath::avx512) return half_quadratic_form_avx512(z, form, dim, shift, term);
  half_quadratic_form_avx2(z, form, dim, shift, term);
#else
  (void)path, (void)z, (void)form, (void)dim, (void)shift, (void)term;
#endif
}

/// term[τ] = −½‖L⁻¹ζτ‖² for every padded row of z (whitened_half_norm_avx512), `y` room for
/// simd_row_padding·dim doubles.
inline void whitened_half_norm(SimdPath path, const SimdRows& z, const double* l, Index ld,
                               const double* inverse_diagonal, Index dim, double* y, double* term) {
#if GPMPC_X86_SIMD
  if (path == SimdPath::avx512)
    return whitened_half_norm_avx512(z, l, ld, inverse_diagonal, dim, y, term);
  whitened_half_norm_avx2(z, l, ld, inverse_diagonal, dim, y, term);
#else
  (void)path, (void)z, (void)l, (void)ld, (void)inverse_diagonal, (void)dim, (void)y, (void)term;
#endif
}

/// (H ζ)ᵀ in SIMD rows of `stride`, for every padded row of z.
inline void form_times_rows(SimdPath path, const SimdRows& z, const double* form, Index dim,
                            double* out, Index stride) {
#if GPMPC_X86_SIMD
  if (path == SimdPath::avx512) return form_times_rows_avx512(z, form, dim, out, stride);
  form_times_rows_avx2(z, form, dim, out, stride);
#else
  (void)path, (void)z, (void)form, (void)dim, (void)out, (void)stride;
#endif
}

/// The part of sum(Cii ∘ Wi), (10b), in the columns [c_begin, c_end) of Cii, with qi
/// zero-padded, c_begin a multiple of simd_row_padding and c_end ≤ Ni.
inline double same_output_sum(SimdPath path, const PairOperands& p, const double* w, Index w_stride,
                              const double* q_i, Index c_begin, Index c_end) {
#if GPMPC_X86_SIMD
  if (path == SimdPath::avx512) return same_output_avx512(p, w, w_stride, q_i, c_begin, c_end);
  return same_output_avx2(p, w, w_stride, q_i, c_begin, c_end);
#else
  (void)path, (void)p, (void)w, (void)w_stride, (void)q_i, (void)c_begin, (void)c_end;
  return 0;
#endif
}

/// The part of βiᵀ Cij βj, (10c), in the columns [c_begin, c_end) of Cij, with
/// beta_i = βi ∘ qi and beta_j = βj ∘ qj zero-padded, c_begin a multiple of simd_row_padding
/// and c_end ≤ Nj.
inline double cross_output_sum(SimdPath path, const PairOperands& p, const double* beta_i,
                               const double* beta_j, Index c_begin, Index c_end) {
#if GPMPC_X86_SIMD
  if (path == SimdPath::avx512) return cross_output_avx512(p, beta_i, beta_j, c_begin, c_end);
  return cross_output_avx2(p, beta_i, beta_j, c_begin, c_end);
#else
  (void)path, (void)p, (void)beta_i, (void)beta_j, (void)c_begin, (void)c_end;
  return 0;
#endif
}

}  // namespace gpmpc::detail
