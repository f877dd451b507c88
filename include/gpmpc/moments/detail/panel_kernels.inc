// The tile kernels of panel_kernels.hpp, written once over the vector type `Simd` of the
// namespace this file is included in (detail/simd_vector.hpp; its expm1 from
// vector_exp_kernels.inc): tiles of `lanes` points τ (one vector) × `lanes` points τ'.
// Included by panel_kernels.hpp only.

/// term[τ] = shift + ½ ζτᵀ F ζτ for every (padded) row τ of z, F = form (D × D, column-major,
/// symmetric): ζᵀFζ = Σ_e ζ_e (F_ee ζ_e + 2 Σ_{d<e} F_ed ζ_d), the lower triangle only.
inline void half_quadratic_form(const SimdRows& z, const double* form, Index dim, double shift,
                                double* term) {
  for (Index r = 0; r < z.size; r += Simd::lanes) {
    V sum = Simd::zero();
    for (Index e = 0; e < dim; ++e) {
      const V ze = Simd::loadu(z.data + e * z.stride + r);
      V below = Simd::zero();  // Σ_{d<e} F(e, d) ζτ,d
      for (Index d = 0; d < e; ++d)
        below = Simd::madd(Simd::set1(form[d * dim + e]), Simd::loadu(z.data + d * z.stride + r),
                           below);
      const V fz = Simd::madd(Simd::set1(form[e * dim + e]), ze, Simd::add(below, below));
      sum = Simd::madd(fz, ze, sum);
    }
    Simd::storeu(term + r, Simd::madd(sum, Simd::set1(0.5), Simd::set1(shift)));
  }
}

/// term[τ] = −½‖L⁻¹ζτ‖² for every padded row of z: L lower triangular (column-major, leading
/// dimension `ld`, the upper triangle unread), `inverse_diagonal` its diagonal's reciprocals,
/// `y` room for lanes·dim doubles. Right-looking: once y_d = (L⁻¹ζ)_d is known it is taken off
/// every later row, so the D updates of a step are independent (a left-looking solve would
/// chain them).
inline void whitened_half_norm(const SimdRows& z, const double* l, Index ld,
                               const double* inverse_diagonal, Index dim, double* y, double* term) {
  constexpr Index lanes = Simd::lanes;
  for (Index r = 0; r < z.size; r += lanes) {
    for (Index d = 0; d < dim; ++d)
      Simd::storeu(y + lanes * d, Simd::loadu(z.data + d * z.stride + r));
    V norm = Simd::zero();
    for (Index d = 0; d < dim; ++d) {
      const V yd = Simd::mul(Simd::loadu(y + lanes * d), Simd::set1(inverse_diagonal[d]));
      norm = Simd::madd(yd, yd, norm);
      for (Index e = d + 1; e < dim; ++e)
        Simd::storeu(y + lanes * e,
                     Simd::nmadd(Simd::set1(l[d * ld + e]), yd, Simd::loadu(y + lanes * e)));
    }
    Simd::storeu(term + r, Simd::mul(norm, Simd::set1(-0.5)));
  }
}

/// out(τ, e) = Σ_d H(e, d) z(τ, d) for every (padded) row τ: (H ζ)ᵀ in SIMD rows of `stride`.
inline void form_times_rows(const SimdRows& z, const double* form, Index dim, double* out,
                            Index stride) {
  for (Index r = 0; r < z.size; r += Simd::lanes)
    for (Index e = 0; e < dim; ++e) {
      V acc = Simd::zero();
      for (Index d = 0; d < dim; ++d)
        acc =
            Simd::madd(Simd::set1(form[d * dim + e]), Simd::loadu(z.data + d * z.stride + r), acc);
      Simd::storeu(out + e * stride + r, acc);
    }
}

/// q[k] = e^r − 1 of Cij(r..r+lanes−1, c + k) for k < lanes: exponents, then expm1, in
/// registers.
inline void q_tile(const PairOperands& p, Index r, Index c, V (&q)[Simd::lanes]) {
  const V row = Simd::loadu(p.row + r);
  for (Index k = 0; k < Simd::lanes; ++k) q[k] = Simd::add(row, Simd::set1(p.col[c + k]));
  for (Index d = 0; d < p.dim; ++d) {
    const V z = Simd::loadu(p.zeta_i.data + d * p.zeta_i.stride + r);
    const double* x = p.cross.data + d * p.cross.stride + c;
    for (Index k = 0; k < Simd::lanes; ++k) q[k] = Simd::madd(z, Simd::set1(x[k]), q[k]);
  }
  for (Index k = 0; k < Simd::lanes; ++k) q[k] = expm1(q[k]);
}

/// The part of sum(Cii ∘ Wi) in the columns [c_begin, c_end) of Cii (c_begin a multiple of
/// lanes), W column-major with `w_stride`, q = qi zero-padded to padded_rows(Ni). Tiles on and
/// below the diagonal only: a diagonal tile (square, both triangles) counts once, a tile below
/// it twice.
inline double same_output(const PairOperands& p, const double* w, Index w_stride, const double* q_i,
                          Index c_begin, Index c_end) {
  constexpr Index lanes = Simd::lanes;
  const Index n = p.zeta_i.size;
  V diagonal = Simd::zero(), below = Simd::zero();
  for (Index c = c_begin; c < c_end; c += lanes) {
    const Index nc = std::min<Index>(lanes, n - c);
    V q_col[lanes];
    for (Index k = 0; k < lanes; ++k) q_col[k] = Simd::set1(q_i[c + k]);
    V column_sum = Simd::zero();
    for (Index r = c; r < n; r += lanes) {
      V q[lanes];
      q_tile(p, r, c, q);
      const Simd::Rows rows = Simd::rows_at(r, n);
      V even = Simd::zero(), odd = Simd::zero();
      for (Index k = 0; k < lanes; k += 2) {
        if (k < nc)
          even = Simd::madd(Simd::mul(q[k], q_col[k]),
                            Simd::load_rows(w + (c + k) * w_stride, rows), even);
        if (k + 1 < nc)
          odd = Simd::madd(Simd::mul(q[k + 1], q_col[k + 1]),
                           Simd::load_rows(w + (c + k + 1) * w_stride, rows), odd);
      }
      const V tile = Simd::mul(Simd::add(even, odd), Simd::loadu(q_i + r));
      if (r == c)
        diagonal = Simd::add(diagonal, tile);
      else
        column_sum = Simd::add(column_sum, tile);
    }
    below = Simd::add(below, column_sum);
  }
  return Simd::reduce_add(diagonal) + 2 * Simd::reduce_add(below);
}

/// The part of uᵀ Eij v in the columns [c_begin, c_end) of Eij = e^r − 1 (c_begin a multiple
/// of lanes), with u, v zero-padded to padded_rows(Ni), padded_rows(Nj): βiᵀCijβj for
/// u = βi ∘ qi, v = βj ∘ qj.
inline double cross_output(const PairOperands& p, const double* beta_i, const double* beta_j,
                           Index c_begin, Index c_end) {
  constexpr Index lanes = Simd::lanes;
  const Index ni = p.zeta_i.size;
  V total = Simd::zero();
  for (Index c = c_begin; c < c_end; c += lanes) {
    V column_sum = Simd::zero();
    for (Index r = 0; r < ni; r += lanes) {
      V q[lanes];
      q_tile(p, r, c, q);
      V even = Simd::mul(q[0], Simd::set1(beta_j[c]));
      V odd = Simd::mul(q[1], Simd::set1(beta_j[c + 1]));
      for (Index k = 2; k < lanes; k += 2) {
        even = Simd::madd(q[k], Simd::set1(beta_j[c + k]), even);
        odd = Simd::madd(q[k + 1], Simd::set1(beta_j[c + k + 1]), odd);
      }
      column_sum = Simd::madd(Simd::add(even, odd), Simd::loadu(beta_i + r), column_sum);
    }
    total = Simd::add(total, column_sum);
  }
  return Simd::reduce_add(total);
}
