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

/// Reduces Cij = Qij − qi qjᵀ of (10b,c) panel by panel — a GEMM of the centred dictionaries
/// for the cross term of r = log Qij − log qi − log qj, then e^r − 1 — and never stores Cij
/// whole, so the working set (N × panel_width entries) stays in L1/L2 cache. The exponent is
/// row[τ] + col[τ'] + ζτᵀ cross[:, τ'], with cross = Hij ζj, and Cij(τ, τ') =
/// qiτ qjτ' (e^r − 1). A reduction over a range of columns writes only the Buffers it is
/// given, so ranges of one pair can be reduced on several threads. Sized at construction; the
/// reductions do not allocate for Scalar = double.
template <typename Scalar>
class PanelPairReductionTpl {
 public:
  using Vector = VectorX<Scalar>;
  using Matrix = MatrixX<Scalar>;

  /// Columns of Cij built, exponentiated and reduced at a time.
  static constexpr Index panel_width = 32;

  /// The buffers of the column-range reductions below, for dictionaries of up to `max_size`
  /// points: one per thread that reduces column ranges at the same time.
  struct Buffers {
    explicit Buffers(Index max_size)
        : panel(Matrix::Zero(max_size, panel_width)), e_v(Vector::Zero(max_size)) {}
    Matrix panel;  // e^r − 1 of one panel, max N × panel_width
    Vector e_v;    // Eij v accumulated over the panels of a range, max N
  };

  /// Buffers for dictionaries of up to `max_size` points.
  explicit PanelPairReductionTpl(Index max_size) : buffers_(max_size) {}

  /// sum(Cii ∘ Wi), (10b), with zeta = ζi (D × Ni), cross = Hii ζi (D × Ni), row and col of
  /// size Ni, Wi = Ki⁻¹ − βiβiᵀ and q = qi of (10a). For double, e^r − 1 by `path`'s kernel.
  Scalar same_output(SimdPath path, const Eigen::Ref<const Matrix>& zeta,
                     const Eigen::Ref<const Matrix>& cross, const Vector& row, const Vector& col,
                     const Eigen::Ref<const Matrix>& w, const Eigen::Ref<const Vector>& q) {
    return same_output_columns(path, zeta, cross, row, col, w, q, 0, zeta.cols(), buffers_);
  }

  /// uᵀ Eij v with Eij = e^r − 1, zeta = ζi (D × Ni), cross = Hij ζj (D × Nj), row of size Ni
  /// and col of size Nj: βiᵀCijβj, (10c), for u = βi ∘ qi, v = βj ∘ qj. For double, e^r − 1
  /// by `path`'s kernel.
  Scalar cross_output(SimdPath path, const Eigen::Ref<const Matrix>& zeta,
                      const Eigen::Ref<const Matrix>& cross, const Vector& row, const Vector& col,
                      const Eigen::Ref<const Vector>& u, const Eigen::Ref<const Vector>& v) {
    return cross_output_columns(path, zeta, cross, row, col, u, v, 0, cross.cols(), buffers_);
  }

  /// The part of sum(Cii ∘ Wi) (same_output()) in the columns [c_begin, c_end) of Cii,
  /// c_begin a multiple of panel_width, in `buffers`. Cii is symmetric: for each column panel
  /// only the rows from the panel's first column down are built; with Wi symmetric too, the
  /// entries below the diagonal count twice.
  static Scalar same_output_columns(SimdPath path, const Eigen::Ref<const Matrix>& zeta,
                                    const Eigen::Ref<const Matrix>& cross, const Vector& row,
                                    const Vector& col, const Eigen::Ref<const Matrix>& w,
                                    const Eigen::Ref<const Vector>& q, Index c_begin, Index c_end,
                                    Buffers& buffers) {
    const Index ni = zeta.cols();
    Scalar result(0);
    for (Index c0 = c_begin; c0 < c_end; c0 += panel_width) {
      const Index nc = std::min(panel_width, c_end - c0), nr = ni - c0;
      auto e = buffers.panel.topLeftCorner(nr, nc);
      multiply_into(e, zeta.middleCols(c0, nr).transpose(), cross.middleCols(c0, nc));
      if constexpr (std::is_same_v<Scalar, double>) {
        // Column k of the panel is column c = c0 + k of Cii: rows c.. only.
        for (Index k = 0; k < nc; ++k) {
          const Index c = c0 + k, len = ni - c;
          double* em1 = e.col(k).data() + k;
          expm1_of_sum_inplace(em1, row.data() + c, col[c], len, path);
          const Eigen::Map<const Eigen::ArrayXd> lower_e(em1, len);
          const double lower =
              (lower_e * w.col(c).tail(len).array() * q.tail(len).array()).sum() * q[c];
          result += 2 * lower - em1[0] * w(c, c) * q[c] * q[c];
        }
      } else {
        (void)path;
        e = ((e.array().colwise() + row.segment(c0, nr).array()).rowwise() +
             col.segment(c0, nc).transpose().array())
                .unaryExpr([](const Scalar& x) { return expm1_of(x, kExpm1Highest); })
                .matrix();
        e = (e.array().colwise() * q.segment(c0, nr).array()).matrix();
        e = (e.array().rowwise() * q.segment(c0, nc).transpose().array()).matrix();
        Scalar all = (e.array() * w.block(c0, c0, nr, nc).array()).sum();
        const Scalar diag_block = (e.topRows(nc).array() * w.block(c0, c0, nc, nc).array()).sum();
        all *= Scalar(2);
        all -= diag_block;
        result += all;
      }
    }
    return result;
  }

  /// The part of uᵀEijv (cross_output()) in the columns [c_begin, c_end) of Eij, c_begin a
  /// multiple of panel_width, in `buffers`: uᵀ(Σ_panels Eij,panel v_panel).
  static Scalar cross_output_columns(SimdPath path, const Eigen::Ref<const Matrix>& zeta,
                                     const Eigen::Ref<const Matrix>& cross, const Vector& row,
                                     const Vector& col, const Eigen::Ref<const Vector>& u,
                                     const Eigen::Ref<const Vector>& v, Index c_begin, Index c_end,
                                     Buffers& buffers) {
    const Index ni = zeta.cols();
    auto e_v = buffers.e_v.head(ni);
    e_v.setZero();
    for (Index c0 = c_begin; c0 < c_end; c0 += panel_width) {
      const Index nc = std::min(panel_width, c_end - c0);
      auto e = buffers.panel.topLeftCorner(ni, nc);
      multiply_into(e, zeta.transpose(), cross.middleCols(c0, nc));
      if constexpr (std::is_same_v<Scalar, double>) {
        for (Index k = 0; k < nc; ++k)
          expm1_of_sum_inplace(e.col(k).data(), row.data(), col[c0 + k], ni, path);
      } else {
        (void)path;
        e = ((e.array().colwise() + row.head(ni).array()).rowwise() +
             col.segment(c0, nc).transpose().array())
                .unaryExpr([](const Scalar& x) { return expm1_of(x, kExpm1Highest); })
                .matrix();
      }
      e_v.noalias() += e * v.segment(c0, nc);
    }
    return u.dot(e_v);
  }

 private:
  Buffers buffers_;
};

}  // namespace gpmpc::detail
