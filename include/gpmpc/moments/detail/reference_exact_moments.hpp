/// \file
/// The exact moments (10a)–(10h) in their plain form, for any scalar: the dictionary in
/// columns, Eigen's exponentials and products, each pair reduced in GEMM panels on the calling
/// thread. The path of automatic differentiation (MomentEvaluatorTpl with an AD scalar), and,
/// for double, the oracle the fast path is tested against.
#pragma once

#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "gpmpc/fwd.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/moments/detail/exact_moment_terms.hpp"
#include "gpmpc/moments/detail/panel_pair_reduction.hpp"
#include "gpmpc/moments/moments.hpp"
#include "gpmpc/moments/simd_path.hpp"
#include "gpmpc/parallel/thread_pool.hpp"

namespace gpmpc::detail {

/// The exact moments of z = g(w), w ~ N(μw, Σw), Σw ≠ 0, before the clean-up of Σz
/// (symmetry, PSD, noise) that MomentEvaluatorTpl applies to every method. The constructor
/// precomputes what does not depend on (μw, Σw) (exact::OutputTermsTpl) and sizes every
/// workspace; refresh() recomputes it after the model was rewritten in place. The interface
/// is FastExactMoments's; the SimdPath and the thread pool are kept but not used.
template <typename Scalar>
class ReferenceExactMomentsTpl {
 public:
  using Vector = VectorX<Scalar>;     ///< A dynamic vector of the scalar.
  using Matrix = MatrixX<Scalar>;     ///< A dynamic matrix of the scalar.
  using Result = MomentsTpl<Scalar>;  ///< The moments evaluate() writes.

  /// Keeps a reference to `model` (it must outlive this object).
  explicit ReferenceExactMomentsTpl(const GpModelTpl<Scalar>& model)
      : model_(&model),
        dim_(model.input_dim()),
        capacity_(model.max_capacity()),
        panels_(capacity_),
        output_(dim_, capacity_),
        pair_(dim_, capacity_) {
    const Index nz = model.output_dim();
    terms_.reserve(static_cast<std::size_t>(nz));
    evaluations_.reserve(static_cast<std::size_t>(nz));
    for (Index i = 0; i < nz; ++i) {
      terms_.emplace_back(dim_, model.output(i).capacity());
      evaluations_.emplace_back(dim_, model.output(i).capacity());
    }
    for (Index i = 0; i < nz; ++i)
      for (Index j = i; j < nz; ++j) pairs_.emplace_back(i, j, dim_);
    refresh_terms();
  }

  /// Recomputes every precomputed term from the model (rewritten in place). Allocates only
  /// where a dictionary outgrew the storage of construction.
  void refresh() {
    if (model_->max_capacity() > capacity_) {
      capacity_ = model_->max_capacity();
      panels_ = PanelPairReductionTpl<Scalar>(capacity_);
      output_ = exact::OutputWorkspaceTpl<Scalar>(dim_, capacity_);
      pair_ = exact::PairWorkspaceTpl<Scalar>(dim_, capacity_);
    }
    for (Index i = 0; i < model_->output_dim(); ++i) {
      const GpOutputTpl<Scalar>& o = model_->output(i);
      if (o.size() > terms(i).w.rows()) {
        terms_[static_cast<std::size_t>(i)] = exact::OutputTermsTpl<Scalar>(dim_, o.capacity());
        evaluation(i).size_for(o.capacity());
      }
    }
    refresh_terms();
  }

  /// Kept for the interface of FastExactMoments; this path computes the same at any.
  /// \throws std::invalid_argument if this CPU does not support `path`.
  void set_path(SimdPath path) {
    require_simd_path(path);
    path_ = path;
  }
  /// The path of set_path() (baseline by default).
  SimdPath path() const { return path_; }
  /// Kept for the interface of FastExactMoments; this path runs on the calling thread.
  void set_thread_pool(std::shared_ptr<ThreadPool> pool) { pool_ = std::move(pool); }
  /// The pool of set_thread_pool(), or nullptr.
  const std::shared_ptr<ThreadPool>& thread_pool() const { return pool_; }

  /// μz, Σz, Σwz and G of (10) at (mean, input_cov), input_cov = Σw symmetric and nonzero,
  /// into `out` (sized D × nz); the contract of FastExactMoments::evaluate().
  MomentStatus evaluate(const Eigen::Ref<const Vector>& mean, const Matrix& input_cov,
                        Result& out) {
    const Index nz = model_->output_dim();
    if (!exact::input_geometries(terms_, input_cov, evaluations_))
      return MomentStatus::covariance_not_psd;
    for (Index i = 0; i < nz; ++i) terms_[static_cast<std::size_t>(i)].center(mean);
    for (Index i = 0; i < nz; ++i)
      if (!output_moments(i, input_cov, out)) return MomentStatus::covariance_not_psd;
    for (const exact::PairGeometryTpl<Scalar>& p : pairs_) {
      Scalar s(0);
      if (!pair_reduction(p, input_cov, s)) return MomentStatus::covariance_not_psd;
      exact::assemble_covariance(p.i, p.j, s, evaluation(p.i), out);
    }
    return exact::finish(terms_, evaluations_, dim_, out);
  }

 private:
  const exact::OutputTermsTpl<Scalar>& terms(Index i) const {
    return terms_[static_cast<std::size_t>(i)];
  }
  exact::OutputEvaluationTpl<Scalar>& evaluation(Index i) {
    return evaluations_[static_cast<std::size_t>(i)];
  }

  void refresh_terms() {
    for (Index i = 0; i < model_->output_dim(); ++i)
      terms_[static_cast<std::size_t>(i)].refresh(model_->output(i));
    for (exact::PairGeometryTpl<Scalar>& p : pairs_) p.refresh(terms(p.i), terms(p.j));
  }

  // (10a,d,e) of output i: μg,i, Σwg[:, i] and Gi into `out`, qi and its terms into
  // evaluation(i). False if Σw + Λi is not positive definite.
  bool output_moments(Index i, const Matrix& input_cov, Result& out) {
    const exact::OutputTermsTpl<Scalar>& t = terms(i);
    exact::OutputEvaluationTpl<Scalar>& e = evaluation(i);
    if (t.size == 0) {
      exact::prior_moments(i, t, e, out);
      return true;
    }
    if (!exact::factor_input_at(t, input_cov, output_)) return false;
    // qτ = exp(log c − ½‖L⁻¹ζτ‖²)
    auto y = output_.whitened_zeta.leftCols(t.size);
    y = t.zeta();
    output_.cov_plus_lambda_llt.solve_lower_in_place(y);
    auto q = output_.beta_q.head(t.size);
    q = Scalar(-0.5) * y.colwise().squaredNorm().transpose();
    q = (q.array() + exact::log_amplitude(t, e)).exp();
    exact::output_mean_terms(i, model_->output(i), t, e, output_, out);
    output_.gain.noalias() = t.zeta() * output_.beta_q.head(t.size);
    exact::output_cross_moments(i, input_cov, output_, out);
    return true;
  }

  // (10f,g) of the pair p into `result`: sum(Cii ∘ Wi) for i = j, βiᵀCijβj otherwise,
  // Cij = Qij − qiqjᵀ, after output_moments() of both outputs. False if M is not positive
  // definite.
  bool pair_reduction(const exact::PairGeometryTpl<Scalar>& p, const Matrix& input_cov,
                      Scalar& result) {
    const exact::OutputTermsTpl<Scalar>& a = terms(p.i);
    const exact::OutputTermsTpl<Scalar>& b = terms(p.j);
    const exact::OutputEvaluationTpl<Scalar>& ea = evaluation(p.i);
    const exact::OutputEvaluationTpl<Scalar>& eb = evaluation(p.j);
    exact::PairWorkspaceTpl<Scalar>& ws = pair_;
    const Index ni = a.size, nj = b.size;
    result = Scalar(0);
    if (ni == 0 || nj == 0) return true;  // Qij has no entry
    Scalar log_c;
    if (!exact::pair_forms(p, ea, eb, input_cov, ws, log_c)) return false;
    exact::half_quadratic_form(p.s_i, ea, a.zeta(), ws, ws.row.head(ni));
    if (p.i == p.j)
      ws.col.head(ni) = ws.row.head(ni);
    else
      exact::half_quadratic_form(p.s_j, eb, b.zeta(), ws, ws.col.head(nj));
    ws.row.head(ni) = ws.row.head(ni).array() + log_c;
    auto hz = ws.cross_zeta.leftCols(nj);
    multiply_into(hz, ws.cross_form, b.zeta());
    if (p.i == p.j)
      result = panels_.same_output(SimdPath::baseline, a.zeta(), hz, ws.row, ws.col,
                                   a.variance_weight(), ea.q.head(ni));
    else
      result = panels_.cross_output(SimdPath::baseline, a.zeta(), hz, ws.row, ws.col,
                                    ea.beta_q.head(ni), eb.beta_q.head(nj));
    return true;
  }

  const exact::OutputEvaluationTpl<Scalar>& evaluation(Index i) const {
    return evaluations_[static_cast<std::size_t>(i)];
  }

  const GpModelTpl<Scalar>* model_;
  Index dim_;
  Index capacity_;  // the largest dictionary the workspaces hold
  std::vector<exact::OutputTermsTpl<Scalar>> terms_;
  std::vector<exact::OutputEvaluationTpl<Scalar>> evaluations_;  // rewritten by evaluate()
  std::vector<exact::PairGeometryTpl<Scalar>> pairs_;            // (i, j ≥ i) in row order
  PanelPairReductionTpl<Scalar> panels_;
  exact::OutputWorkspaceTpl<Scalar> output_;
  exact::PairWorkspaceTpl<Scalar> pair_;
  SimdPath path_ = SimdPath::baseline;
  std::shared_ptr<ThreadPool> pool_;
};

}  // namespace gpmpc::detail
