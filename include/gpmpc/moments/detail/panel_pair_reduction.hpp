/// \file
/// The reduction of (10f,g) over one output pair in GEMM panels: the layout of the exact
/// moments' Qij for D > small_dim_max and for AD scalars (MomentEvaluatorTpl).
#pragma once

#include <algorithm>
#include <type_traits>

#include "gpmpc/fwd.hpp"
#include "gpmpc/moments/detail/scalar_ops.hpp"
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

  /// Buffers for dictionaries of up to `max_size` points.
  explicit PanelPairReductionTpl(Index max_size)
      : panel_(Matrix::Zero(max_size, panel_width)), q_beta_(Vector::Zero(max_size)) {}

  /// sum(Qii ∘ Wi), (10b), with zeta = ζi (D × Ni), cross = Hii ζi (D × Ni), row and col of
  /// size Ni and Wi = Ki⁻¹ − βiβiᵀ. Qii is symmetric: for each column panel only the rows from
  /// the panel's first column down are built; with Wi symmetric too, the entries below the
  /// diagonal count twice.
  Scalar same_output(const Eigen::Ref<const Matrix>& zeta, const Eigen::Ref<const Matrix>& cross,
                     const Vector& row, const Vector& col, const Eigen::Ref<const Matrix>& w) {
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
          exp_of_sum_inplace(q, row.data() + c, col[c], len);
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
  /// col of size Nj: βiᵀ(Σ_panels Qij,panel βj,panel).
  Scalar cross_output(const Eigen::Ref<const Matrix>& zeta, const Eigen::Ref<const Matrix>& cross,
                      const Vector& row, const Vector& col, const Eigen::Ref<const Vector>& beta_i,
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
          exp_of_sum_inplace(e.col(k).data(), row.data(), col[c0 + k], ni);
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

 private:
  Matrix panel_;   // Q entries of one panel, max N × panel_width
  Vector q_beta_;  // Qij βj accumulated over the panels, max N
};

}  // namespace gpmpc::detail
