/// \file
/// The reduction of (10f,g) over one output pair in panels: the layout of the exact moments'
/// Qij for D > small_dim_max and for AD scalars (MomentEvaluatorTpl). Portable GEMM panels, or
/// for double on a SIMD path the fused tiles of panel_kernels.hpp.
#pragma once

#include <algorithm>
#include <type_traits>

#include "gpmpc/fwd.hpp"
#include "gpmpc/moments/detail/panel_kernels.hpp"
#include "gpmpc/moments/detail/scalar_ops.hpp"
#include "gpmpc/moments/simd_path.hpp"
#include "gpmpc/moments/vector_exp.hpp"

namespace gpmpc::detail {

/// Builds Qij panel by panel — a GEMM of the centred dictionaries for the cross term, then the
/// exponential — reduces each panel at once and never stores Qij whole, so the working set
/// (N × panel_width entries) stays in L1/L2 cache. The exponent of (10f) is
/// row[τ] + col[τ'] + ζτᵀ cross[:, τ'], with cross = Hij ζj. Sized at construction; the
/// reductions do not allocate for Scalar = double.
template <typename Scalar>
class PanelPairReductionTpl {
 public:
  using Vector = VectorX<Scalar>;
  using Matrix = MatrixX<Scalar>;

  /// Columns of Qij built, exponentiated and reduced at a time.
  static constexpr Index panel_width = 32;

  /// Buffers for dictionaries of up to `max_size` points in `dim` dimensions.
  PanelPairReductionTpl(Index dim, Index max_size)
      : panel_(Matrix::Zero(max_size, panel_width)), q_beta_(Vector::Zero(max_size)) {
    if constexpr (std::is_same_v<Scalar, double>) {
      const Index padded = padded_rows(max_size);
      simd_row_.setZero(padded);
      simd_col_.setZero(padded);
      simd_cross_.setZero(padded, dim);
    }
  }

  /// sum(Qii ∘ Wi), (10b), with zeta = ζi (D × Ni), cross = Hii ζi (D × Ni), row and col of
  /// size Ni and Wi = Ki⁻¹ − βiβiᵀ. Qii is symmetric: for each column panel only the rows from
  /// the panel's first column down are built; with Wi symmetric too, the entries below the
  /// diagonal count twice. For double, the exponentials by `path`'s kernel.
  Scalar same_output(SimdPath path, const Eigen::Ref<const Matrix>& zeta,
                     const Eigen::Ref<const Matrix>& cross, const Vector& row, const Vector& col,
                     const Eigen::Ref<const Matrix>& w) {
    const Index ni = zeta.cols();
    Scalar result(0);
    for (Index c0 = 0; c0 < ni; c0 += panel_width) {
      const Index nc = std::min(panel_width, ni - c0), nr = ni - c0;
      auto e = panel_.topLeftCorner(nr, nc);
      multiply_into(e, zeta.middleCols(c0, nr).transpose(), cross.middleCols(c0, nc));
      if constexpr (std::is_same_v<Scalar, double>) {
        // Column k of the panel is column c = c0 + k of Qii: exponentiate rows c.. only.
        for (Index k = 0; k < nc; ++k) {
          const Index c = c0 + k, len = ni - c;
          double* q = e.col(k).data() + k;
          exp_of_sum_inplace(q, row.data() + c, col[c], len, path);
          const double lower = Eigen::Map<const VectorXd>(q, len).dot(w.col(c).tail(len));
          result += 2 * lower - q[0] * w(c, c);
        }
      } else {
        e = ((e.array().colwise() + row.segment(c0, nr).array()).rowwise() +
             col.segment(c0, nc).transpose().array())
                .exp()
                .matrix();
        Scalar all = (e.array() * w.block(c0, c0, nr, nc).array()).sum();
        const Scalar diag_block = (e.topRows(nc).array() * w.block(c0, c0, nc, nc).array()).sum();
        all *= Scalar(2);
        all -= diag_block;
        result += all;
      }
    }
    return result;
  }

  /// βiᵀQijβj, (10c), with zeta = ζi (D × Ni), cross = Hij ζj (D × Nj), row of size Ni and
  /// col of size Nj: βiᵀ(Σ_panels Qij,panel βj,panel). For double, the exponentials by
  /// `path`'s kernel.
  Scalar cross_output(SimdPath path, const Eigen::Ref<const Matrix>& zeta,
                      const Eigen::Ref<const Matrix>& cross, const Vector& row, const Vector& col,
                      const Eigen::Ref<const Vector>& beta_i,
                      const Eigen::Ref<const Vector>& beta_j) {
    const Index ni = zeta.cols(), nj = cross.cols();
    auto u = q_beta_.head(ni);
    u.setZero();
    for (Index c0 = 0; c0 < nj; c0 += panel_width) {
      const Index nc = std::min(panel_width, nj - c0);
      auto e = panel_.topLeftCorner(ni, nc);
      multiply_into(e, zeta.transpose(), cross.middleCols(c0, nc));
      if constexpr (std::is_same_v<Scalar, double>) {
        for (Index k = 0; k < nc; ++k)
          exp_of_sum_inplace(e.col(k).data(), row.data(), col[c0 + k], ni, path);
      } else {
        e = ((e.array().colwise() + row.head(ni).array()).rowwise() +
             col.segment(c0, nc).transpose().array())
                .exp()
                .matrix();
      }
      u.noalias() += e * beta_j.segment(c0, nc);
    }
    return beta_i.dot(u);
  }

  /// sum(Qii ∘ Wi), (10b), on a SIMD `path` (not baseline; double only), from ζi in SIMD
  /// rows, the self form A = Hii − Λi⁻¹ and cross form Hii (D × D), log c of (10f) and Wi:
  /// the exponent row(τ) + col(τ') + ζτᵀHiiζτ' with col(τ) = ½ζτᵀAζτ, row = col + log c.
  double same_output(SimdPath path, const SimdRows& zeta, const MatrixXd& self_form,
                     const MatrixXd& cross_form, double log_c,
                     const Eigen::Ref<const MatrixXd>& w) {
    const Index dim = self_form.rows(), padded = padded_rows(zeta.size);
    half_quadratic_form(path, zeta, self_form.data(), dim, 0.0, simd_col_.data());
    simd_row_.head(padded) = simd_col_.head(padded).array() + log_c;
    form_times_rows(path, zeta, cross_form.data(), dim, simd_cross_.data(), simd_cross_.rows());
    return same_output_sum(path, operands(zeta, zeta, dim), w.data(), w.outerStride());
  }

  /// βiᵀQijβj, (10c), on a SIMD `path`, from ζi, ζj in SIMD rows, the self forms
  /// Hii − Λi⁻¹ and Hjj − Λj⁻¹, the cross form Hij, log c and βi, βj zero-padded to
  /// padded_rows(Ni), padded_rows(Nj).
  double cross_output(SimdPath path, const SimdRows& zeta_i, const SimdRows& zeta_j,
                      const MatrixXd& self_form_i, const MatrixXd& self_form_j,
                      const MatrixXd& cross_form, double log_c, const double* beta_i,
                      const double* beta_j) {
    const Index dim = cross_form.rows();
    half_quadratic_form(path, zeta_i, self_form_i.data(), dim, log_c, simd_row_.data());
    half_quadratic_form(path, zeta_j, self_form_j.data(), dim, 0.0, simd_col_.data());
    form_times_rows(path, zeta_j, cross_form.data(), dim, simd_cross_.data(), simd_cross_.rows());
    return cross_output_sum(path, operands(zeta_i, zeta_j, dim), beta_i, beta_j);
  }

 private:
  PairOperands operands(const SimdRows& zeta_i, const SimdRows& zeta_j, Index dim) const {
    return {zeta_i,
            zeta_j,
            simd_row_.data(),
            simd_col_.data(),
            {simd_cross_.data(), simd_cross_.rows(), zeta_j.size},
            dim};
  }

  Matrix panel_;   // Q entries of one panel, max N × panel_width
  Vector q_beta_;  // Qij βj accumulated over the panels, max N
  // The SIMD paths' exponent terms row(τ) and col(τ'), and (Hij ζj)ᵀ in SIMD rows: padded
  // max N (× D); double only.
  VectorXd simd_row_, simd_col_;
  MatrixXd simd_cross_;
};

}  // namespace gpmpc::detail
