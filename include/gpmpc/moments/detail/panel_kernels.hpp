/// \file
/// The SIMD kernels of the exact moments' pair reduction (10f,g) for double on x86-64, at
/// AVX2 + FMA (four lanes) and AVX-512F (eight lanes), chosen at run time (SimdPath): the
/// exponent r of each entry of Cij = Qij − qiqjᵀ, its e^r − 1 and its weighted sum are
/// computed in registers, tile by tile, with no panel stored. Eigen picks its packet width from the
/// compiler's flags, not from target attributes (and Eigen code compiled at two widths in one
/// program would break the one-definition rule), hence kernels over intrinsics compiled in
/// target regions here (detail/simd_vector.hpp).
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
// The kernels of panel_kernels.inc, once per instruction set with tiles: avx2:: (4 × 4) and
// avx512:: (8 × 8), each in its target region.
GPMPC_AVX2_REGION_BEGIN
namespace avx2 {
#include "gpmpc/moments/detail/panel_kernels.inc"
}  // namespace avx2
GPMPC_TARGET_REGION_END
GPMPC_AVX512_REGION_BEGIN
namespace avx512 {
#include "gpmpc/moments/detail/panel_kernels.inc"
}  // namespace avx512
GPMPC_TARGET_REGION_END
#endif  // GPMPC_X86_SIMD

// ---------------------------------------------------------------------------------------------
// Dispatch on a SimdPath other than baseline (which the CPU must support).

/// term[τ] = shift + ½ ζτᵀ F ζτ for every padded row of z, F symmetric.
inline void half_quadratic_form(SimdPath path, const SimdRows& z, const double* form, Index dim,
                                double shift, double* term) {
#if GPMPC_X86_SIMD
  if (path == SimdPath::avx512) return avx512::half_quadratic_form(z, form, dim, shift, term);
  avx2::half_quadratic_form(z, form, dim, shift, term);
#else
  (void)path, (void)z, (void)form, (void)dim, (void)shift, (void)term;
#endif
}

/// term[τ] = −½‖L⁻¹ζτ‖² for every padded row of z (panel_kernels.inc), `y` room for
/// simd_row_padding·dim doubles.
inline void whitened_half_norm(SimdPath path, const SimdRows& z, const double* l, Index ld,
                               const double* inverse_diagonal, Index dim, double* y, double* term) {
#if GPMPC_X86_SIMD
  if (path == SimdPath::avx512)
    return avx512::whitened_half_norm(z, l, ld, inverse_diagonal, dim, y, term);
  avx2::whitened_half_norm(z, l, ld, inverse_diagonal, dim, y, term);
#else
  (void)path, (void)z, (void)l, (void)ld, (void)inverse_diagonal, (void)dim, (void)y, (void)term;
#endif
}

/// (H ζ)ᵀ in SIMD rows of `stride`, for every padded row of z.
inline void form_times_rows(SimdPath path, const SimdRows& z, const double* form, Index dim,
                            double* out, Index stride) {
#if GPMPC_X86_SIMD
  if (path == SimdPath::avx512) return avx512::form_times_rows(z, form, dim, out, stride);
  avx2::form_times_rows(z, form, dim, out, stride);
#else
  (void)path, (void)z, (void)form, (void)dim, (void)out, (void)stride;
#endif
}

/// The part of sum(Cii ∘ Wi), (10b), in the columns [c_begin, c_end) of Cii, with qi
/// zero-padded, c_begin a multiple of simd_row_padding and c_end ≤ Ni.
inline double same_output_sum(SimdPath path, const PairOperands& p, const double* w, Index w_stride,
                              const double* q_i, Index c_begin, Index c_end) {
#if GPMPC_X86_SIMD
  if (path == SimdPath::avx512) return avx512::same_output(p, w, w_stride, q_i, c_begin, c_end);
  return avx2::same_output(p, w, w_stride, q_i, c_begin, c_end);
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
  if (path == SimdPath::avx512) return avx512::cross_output(p, beta_i, beta_j, c_begin, c_end);
  return avx2::cross_output(p, beta_i, beta_j, c_begin, c_end);
#else
  (void)path, (void)p, (void)beta_i, (void)beta_j, (void)c_begin, (void)c_end;
  return 0;
#endif
}

}  // namespace gpmpc::detail
