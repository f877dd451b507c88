/// \file
/// The reduction of (10f,g) over one output pair in panels: the layout of the exact moments'
/// Qij for D > small_dim_max on the baseline SimdPath and for AD scalars (MomentEvaluatorTpl):
/// portable GEMM panels (the SIMD paths take the fused tiles of panel_kernels.hpp).
#pragma once

#include <algorithm>
#include <type_traits>

#include "gpmpc/fwd.hpp"
#include "gpmpc/moments/detail/scalar_ops.hpp"
#include "gpmpc/moments/simd_path.hpp"
#include "gpmpc/moments/vector_exp.hpp"

namespace gpmpc::detail {

/// Builds Qij panel by panel — a GEMM of the centred dictionaries for the cross term, then the
/// exponential — reduces each panel at once and never stores Qij whole, so the working set
/// (N × panel_width entries) stays in L1/L2 cache. The exponent of (10f) is
/// row[τ] + col[τ'] + ζτᵀ cross[:, τ'], with cross = Hij ζj. A reduction over a range of
/// columns writes only the Buffers it is given, so ranges of one pair can be reduced on
/// several threads. Sized at construction; the reductions do not allocate for Scalar = double.
template <typename Scalar>
class PanelPairReductionTpl {
 public:
  using Vector = VectorX<Scalar>;
  using Matrix = MatrixX<Scalar>;

  /// Columns of Qij built, exponentiated and reduced at a time.
  static constexpr Index panel_width = 32;

  /// The buffers of the column-range reductions below, for dictionaries of up to `max_size`
  /// points: one per thread that reduces column ranges at the same time.
  struct Buffers {
    explicit Buffers(Index max_size)
        : panel(Matrix::Zero(max_size, panel_width)), q_beta(Vector::Zero(max_size)) {}
    Matrix panel;   // Q entries of one panel, max N × panel_width
    Vector q_beta;  // Qij βj accumulated over the panels of a range, max N
  };

  /// Buffers for dictionaries of up to `max_size` points.
  explicit PanelPairReductionTpl(Index max_size) : buffers_(max_size) {}

  /// sum(Qii ∘ Wi), (10b), with zeta = ζi (D × Ni), cross = Hii ζi (D × Ni), row and col of
  /// size Ni and Wi = Ki⁻¹ − βiβiᵀ. For double, the exponentials by `path`'s kernel.
  Scalar same_output(SimdPath path, const Eigen::Ref<const Matrix>& zeta,
                     const Eigen::Ref<const Matrix>& cross, const Vector& row, const Vector& col,
                     const Eigen::Ref<const Matrix>& w) {
    return same_output_columns(path, zeta, cross, row, col, w, 0, zeta.cols(), buffers_);
  }

  /// βiᵀQijβj, (10c), with zeta = ζi (D × Ni), cross = Hij ζj (D × Nj), row of size Ni and
  /// col of size Nj. For double, the exponentials by `path`'s kernel.
  Scalar cross_output(SimdPath path, const Eigen::Ref<const Matrix>& zeta,
                      const Eigen::Ref<const Matrix>& cross, const Vector& row, const Vector& col,
                      const Eigen::Ref<const Vector>& beta_i,
                      const Eigen::Ref<const Vector>& beta_j) {
    return cross_output_columns(path, zeta, cross, row, col, beta_i, beta_j, 0, cross.cols(),
                                buffers_);
  }

  /// The part of sum(Qii ∘ Wi) (same_output()) in the columns [c_begin, c_end) of Qii,
  /// c_begin a multiple of panel_width, in `buffers`. Qii is symmetric: for each column panel
  /// only the rows from the panel's first column down are built; with Wi symmetric too, the
  /// entries below the diagonal count twice.
  static Scalar same_output_columns(SimdPath path, const Eigen::Ref<const Matrix>& zeta,
                                    const Eigen::Ref<const Matrix>& cross, const Vector& row,
                                    const Vector& col, const Eigen::Ref<const Matrix>& w,
                                    Index c_begin, Index c_end, Buffers& buffers) {
    const Index ni = zeta.cols();
    Scalar result(0);
    for (Index c0 = c_begin; c0 < c_end; c0 += panel_width) {
      const Index nc = std::min(panel_width, c_end - c0), nr = ni - c0;
      auto e = buffers.panel.topLeftCorner(nr, nc);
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
        (void)path;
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

  /// The part of βiᵀQijβj (cross_output()) in the columns [c_begin, c_end) of Qij, c_begin a
  /// multiple of panel_width, in `buffers`: βiᵀ(Σ_panels Qij,panel βj,panel).
  static Scalar cross_output_columns(SimdPath path, const Eigen::Ref<const Matrix>& zeta,
                                     const Eigen::Ref<const Matrix>& cross, const Vector& row,
                                     const Vector& col, const Eigen::Ref<const Vector>& beta_i,
                                     const Eigen::Ref<const Vector>& beta_j, Index c_begin,
                                     Index c_end, Buffers& buffers) {
    const Index ni = zeta.cols();
    auto u = buffers.q_beta.head(ni);
    u.setZero();
    for (Index c0 = c_begin; c0 < c_end; c0 += panel_width) {
      const Index nc = std::min(panel_width, c_end - c0);
      auto e = buffers.panel.topLeftCorner(ni, nc);
      multiply_into(e, zeta.transpose(), cross.middleCols(c0, nc));
      if constexpr (std::is_same_v<Scalar, double>) {
        for (Index k = 0; k < nc; ++k)
          exp_of_sum_inplace(e.col(k).data(), row.data(), col[c0 + k], ni, path);
      } else {
        (void)path;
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
  Buffers buffers_;
};

}  // namespace gpmpc::detail
