/// \file
/// MomentEvaluatorTpl: moments of z = g(w) at an uncertain input w ~ N(μw, Σw) for a
/// GpModelTpl, by mean equivalence, first-order Taylor (eq. (9)) or exact moment matching for
/// the SE kernel (eq. (10a)–(10h)). Conventions (orientation, noise, status): docs/conventions.md.
/// The paths live in moments/detail/: the posterior at μw (model_posterior.hpp, and
/// chained_posterior.hpp for first-order AD scalars) and the exact moments (exact_moments.hpp,
/// reducing each output pair in the flat small-D layout, flat_pair_reduction.hpp, or in GEMM
/// panels, panel_pair_reduction.hpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/moments/detail/chained_posterior.hpp"
#include "gpmpc/moments/detail/exact_moments.hpp"
#include "gpmpc/moments/detail/model_posterior.hpp"
#include "gpmpc/moments/detail/panel_pair_reduction.hpp"
#include "gpmpc/moments/detail/scalar_ops.hpp"
#include "gpmpc/moments/moments.hpp"
#include "gpmpc/moments/psd_check.hpp"
#include "gpmpc/moments/psd_projection.hpp"
#include "gpmpc/moments/simd_path.hpp"
#include "gpmpc/parallel/thread_pool.hpp"

namespace gpmpc {

/// Evaluates the moments μz = E[z], Σz = Cov(z), Σwz = Cov(w, z) (and the gain G with
/// Σwz = Σw G) of z = g(w), w ~ N(μw, Σw), where g is a GpModelTpl (nz independent SE-ARD GPs
/// on w ∈ R^D), docs/method.md §3. Shapes, units, noise option and status: docs/conventions.md.
/// An output with a prior mean m and output scale s (zi = mi + si·gi, OutputScalingTpl) has
/// the moments of its normalised GP gi mapped exactly: μz,i = mi + si·μg,i,
/// Σz,ij = si sj Σg,ij, Σwz[:, i] = si Σwg[:, i] (and G likewise), and noise variance si²σv,i².
///
/// The evaluator is the mutable workspace of the (constant) model, in the spirit of
/// Pinocchio's Model/Data split: the constructor sizes every buffer for the model's largest
/// dictionary and precomputes what does not depend on (μw, Σw) — Λi⁻¹, log det Λi, the
/// transposed dictionaries and Wi = Ki⁻¹ − βiβiᵀ of eq. (10b) — so that evaluate() neither
/// allocates (for Scalar = double) nor resizes. One evaluator is not thread-safe; use one per
/// thread (they may share the model).
///
/// The model may be rewritten in place while the evaluator refers to it (GpModelTpl::assign,
/// OnlineGpOutput::copy_to): evaluate() compares the model's revision() with the one it
/// precomputed for and, if it changed, first recomputes the precomputed terms, in O(Σ Ni² + D)
/// and without allocation as long as every dictionary fits the capacity the model had when the
/// evaluator was built (GpModelTpl::reserve; docs/online.md).
///
/// With `Scalar` an automatic-differentiation type (Eigen::AutoDiffScalar, built from
/// `model.cast<AD>()`), the same formulas are evaluated so μz, Σz, Σwz can be differentiated
/// w.r.t. μw and Σw; the input checks then look at the values only, and the eigenvalue
/// clipping of Σz (non-smooth, and a rounding safeguard only) is skipped. For a first-order
/// AD scalar the posterior at μw that mean equivalence and Taylor need (μ, ∂μ/∂w, σ²) is
/// evaluated in double with its derivatives in w and chained into the scalar's derivatives
/// (detail::ChainedPosteriorTpl): the same first derivatives at a fraction of the cost.
template <typename Scalar>
class MomentEvaluatorTpl {
 public:
  using Vector = VectorX<Scalar>;     ///< A dynamic vector of the scalar.
  using Matrix = MatrixX<Scalar>;     ///< A dynamic matrix of the scalar.
  using Model = GpModelTpl<Scalar>;   ///< The GP model evaluated.
  using Result = MomentsTpl<Scalar>;  ///< The moments an evaluation writes.

  /// Columns of Qi,j built, exponentiated and reduced at a time, eq. (10f): Qi,j is never
  /// stored whole, so the working set (N × 32 doubles) stays in L1/L2 cache.
  static constexpr Index panel_width = detail::PanelPairReductionTpl<Scalar>::panel_width;
  /// Input dimensions up to which plain loops replace Eigen products and the Cholesky
  /// factorisations, and (for double on the baseline SimdPath) the flat small-D layout of (10f)
  /// replaces the GEMM panels.
  static constexpr Index small_dim_max = detail::small_dim_max;

  /// Keeps a reference to `model` (it must outlive the evaluator) and sizes every workspace.
  /// \param model  nz ≥ 1 outputs on a D-dimensional input; dictionaries may differ in size
  ///               (also 0: that output is its prior).
  /// \param noise  whether σv,i² is added to Σz,ii (the same for every method).
  /// \throws std::invalid_argument if the model has no output.
  explicit MomentEvaluatorTpl(const Model& model, Noise noise = Noise::exclude)
      : model_(&with_outputs(model)),
        noise_(noise),
        dim_(model.input_dim()),
        nz_(model.output_dim()),
        posterior_(model),
        exact_(model),
        input_cov_(Matrix::Zero(dim_, dim_)),
        input_psd_(dim_),
        psd_(nz_),
        noise_variance_(nz_),
        posterior_variance_(Vector::Zero(nz_)),
        jacobian_t_(Matrix::Zero(dim_, nz_)),
        cov_jacobian_t_(Matrix::Zero(dim_, nz_)),
        revision_(model.revision()) {
    for (Index i = 0; i < nz_; ++i) noise_variance_[i] = model.output(i).noise_variance();
  }

  /// Moments of z = g(w), w ~ N(mean, cov), by `method`, into `out`.
  ///
  /// \param method mean equivalence, Taylor or exact moments (see MomentMethod).
  /// \param mean  μw, size D.
  /// \param cov   Σw, D × D, symmetric positive semi-definite (singular is fine: the common
  ///              case Σw = [Σx, −ΣxKᵀ; −KΣx, KΣxKᵀ] is rank-deficient). Σw = 0 gives the
  ///              posterior at μw for every method (and G = Jᵀ for Taylor and exact).
  /// \param out   resized to (D, nz) if its sizes differ; no allocation if it came from
  ///              make_result(). On any status but success it is zeroed.
  /// \returns success, or why the input was rejected (see MomentStatus).
  /// \throws std::invalid_argument if mean or cov has the wrong size (a programming error).
  MomentStatus evaluate(MomentMethod method, const Eigen::Ref<const VectorX<Scalar>>& mean,
                        const Eigen::Ref<const MatrixX<Scalar>>& cov, Result& out) {
    if (mean.size() != dim_ || cov.rows() != dim_ || cov.cols() != dim_) throw_size(mean, cov);
    if (model_->revision() != revision_) refresh();
    if (out.mean.size() != nz_ || out.cov.rows() != nz_ || out.cov.cols() != nz_ ||
        out.cross_cov.rows() != dim_ || out.cross_cov.cols() != nz_ ||
        out.cross_gain.rows() != dim_ || out.cross_gain.cols() != nz_ ||
        out.variance_error_bound.size() != nz_)
      out.resize(dim_, nz_);
    out.variance_error_bound.setZero();

    MomentStatus status = check_input(mean, cov);
    bool inaccurate = false;
    if (status == MomentStatus::success) {
      switch (method) {
        case MomentMethod::mean_equivalent:
          posterior(mean, out);
          break;
        case MomentMethod::taylor:
          taylor(mean, out);
          break;
        case MomentMethod::exact:
          // Σw = 0 reduces (10) to the posterior at μw (docs/method.md §3): take it exactly. Taylor
          // at Σw = 0 is that posterior, with the gain G = Jᵀ that is (10d)'s limit.
          if (input_cov_is_zero_)
            taylor(mean, out);
          else
            status = exact_.evaluate(mean, input_cov_, out);
          inaccurate = status == MomentStatus::inaccurate;
          if (inaccurate) status = MomentStatus::success;
          break;
      }
    }
    // Σz is diagonal by construction for mean equivalence and for Σw = 0: nothing to clip.
    const bool full_cov = method != MomentMethod::mean_equivalent && !input_cov_is_zero_;
    if (status == MomentStatus::success) status = finish(out, full_cov);
    if (status == MomentStatus::success && inaccurate) return MomentStatus::inaccurate;
    if (status != MomentStatus::success) {
      out.mean.setZero();
      out.cov.setZero();
      out.cross_cov.setZero();
      out.cross_gain.setZero();
      out.variance_error_bound.setZero();
    }
    return status;
  }

  /// A result sized for this model: mean nz, cov nz × nz, cross_cov and cross_gain D × nz.
  Result make_result() const { return Result(dim_, nz_); }
  /// The instruction set of the exact moments' kernels for Scalar = double (eq. (10a),
  /// (10f,g)): by default the widest this CPU supports (widest_simd_path()). The paths agree to
  /// within rounding (docs/performance.md, "The SIMD paths"); setting one is for tests and
  /// benchmarks. AD scalars always take the portable path.
  /// \throws std::invalid_argument if this CPU does not support `path`.
  void set_simd_path(SimdPath path) { exact_.set_path(path); }
  /// The instruction set of the exact moments' kernels.
  SimdPath simd_path() const { return exact_.path(); }
  /// Threads that share the exact moments' pair reductions (Scalar = double; on the baseline
  /// SimdPath D > small_dim_max): the caller of evaluate() and the pool's workers reduce fixed
  /// chunks of columns of each Qij, added in a fixed order, so the moments are bitwise those of the
  /// single-threaded evaluator (no pool, the default) on every SimdPath. Small problems (fewer
  /// than detail::PairChunks::parallel_entries_min Q entries) stay on the caller; the other
  /// methods and the flat layout (baseline path, D ≤ small_dim_max) ignore the pool. The pool
  /// serves one evaluate() at a time (a second, concurrent one runs on its own caller): share it
  /// among the evaluators of one thread, e.g. a controller's propagators
  /// (GpSystem::set_moment_thread_pool). nullptr returns to the caller alone. Allocates a workspace
  /// per thread; evaluate() still does not allocate. \throws std::invalid_argument if Scalar is not
  /// double and `pool` is not null.
  void set_thread_pool(std::shared_ptr<ThreadPool> pool) {
    if (pool && !std::is_same_v<Scalar, double>)
      throw std::invalid_argument(
          "MomentEvaluator: a thread pool serves the double-precision evaluator only");
    exact_.set_thread_pool(std::move(pool));
  }
  /// The pool of set_thread_pool(), or nullptr (single-threaded).
  const std::shared_ptr<ThreadPool>& thread_pool() const { return exact_.thread_pool(); }
  /// Whether σv,i² is added to Σz,ii.
  Noise noise() const { return noise_; }
  /// The model the evaluator refers to.
  const Model& model() const { return *model_; }
  /// D = nw, the input dimension.
  Index input_dim() const { return dim_; }
  /// nz, the number of outputs.
  Index output_dim() const { return nz_; }

 private:
  static constexpr bool is_arithmetic = std::is_arithmetic_v<Scalar>;
  // The posterior at μw: chained through double for first-order AD scalars, else the model's.
  using Posterior =
      std::conditional_t<detail::is_first_order_ad<Scalar>::value,
                         detail::ChainedPosteriorTpl<Scalar>, detail::ModelPosteriorTpl<Scalar>>;

  static const Model& with_outputs(const Model& model) {
    if (model.output_dim() == 0)
      throw std::invalid_argument("MomentEvaluator: the GP model has no output");
    return model;
  }

  // Follows the model, rewritten in place since the last evaluation.
  void refresh() {
    posterior_.refresh(*model_);
    exact_.refresh();
    for (Index i = 0; i < nz_; ++i) noise_variance_[i] = model_->output(i).noise_variance();
    revision_ = model_->revision();
  }

  [[noreturn]] void throw_size(const Eigen::Ref<const VectorX<Scalar>>& mean,
                               const Eigen::Ref<const MatrixX<Scalar>>& cov) const {
    throw std::invalid_argument("MomentEvaluator::evaluate: the model has input dimension " +
                                std::to_string(dim_) + " but the mean has size " +
                                std::to_string(mean.size()) + " and the covariance is " +
                                std::to_string(cov.rows()) + "x" + std::to_string(cov.cols()));
  }

  // Finite, symmetric within 1e-9 (relative), PSD within −1e-9·max(1, ‖Σw‖∞). Leaves the
  // symmetrised Σw in input_cov_ (the formulas assume exact symmetry).
  MomentStatus check_input(const Eigen::Ref<const VectorX<Scalar>>& mean,
                           const Eigen::Ref<const MatrixX<Scalar>>& cov) {
    using std::abs;
    using std::isfinite;
    for (Index d = 0; d < dim_; ++d)
      if (!isfinite(value_of(mean[d]))) return MomentStatus::input_not_finite;
    double max_abs = 0, max_asym = 0, norm = 0;  // norm: ‖Σw‖∞, the largest row sum of |Σw|
    for (Index c = 0; c < dim_; ++c) {
      double column_sum = 0;  // of column c, = row c's sum up to the asymmetry
      for (Index r = 0; r < dim_; ++r) {
        const double v = value_of(cov(r, c));
        if (!isfinite(v)) return MomentStatus::input_not_finite;
        max_abs = std::max(max_abs, abs(v));
        max_asym = std::max(max_asym, abs(v - value_of(cov(c, r))));
        column_sum += abs(v);
      }
      norm = std::max(norm, column_sum);
    }
    if (max_asym > 1e-9 * max_abs) return MomentStatus::covariance_not_symmetric;
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < dim_; ++r) {
        const Scalar a = cov(r, c), b = cov(c, r);  // copies: AD may pad derivative vectors
        input_cov_(r, c) = detail::half_sum(a, b);
      }
    // With AD scalars the shortcut Σw = 0 would lose ∂/∂Σw (e.g. ∂μz/∂Σw = ½∇²μ ≠ 0): take it
    // only if the derivatives vanish too; (10) itself is well defined at Σw = 0 (M = I).
    input_cov_is_zero_ = (max_abs == 0);
    if constexpr (!is_arithmetic) {
      for (Index c = 0; c < dim_ && input_cov_is_zero_; ++c)
        for (Index r = 0; r < dim_ && input_cov_is_zero_; ++r)
          input_cov_is_zero_ = detail::is_exactly_zero(input_cov_(r, c));
    }
    if (max_abs == 0) return MomentStatus::success;
    // Beyond ~1e154 the products of Σw's entries that the moments form (ΣwJᵀ, Σw(Σw + Λ)⁻¹ …)
    // overflow: numerical_failure, as for any input whose moments overflow.
    if (!isfinite(norm * norm)) return MomentStatus::numerical_failure;
    if (!input_psd_.accepts(input_cov_, norm)) return MomentStatus::covariance_not_psd;
    return MomentStatus::success;
  }

  // Mean equivalence: μz = μGP(μw), Σz = diag σ²GP(μw), Σwz = 0, G = 0.
  void posterior(const Eigen::Ref<const Vector>& mean, Result& out) {
    for (Index i = 0; i < nz_; ++i)
      posterior_.mean_and_variance(i, mean, out.mean[i], posterior_variance_[i]);
    out.cov.setZero();
    out.cov.diagonal() = posterior_variance_;
    out.cross_cov.setZero();
    out.cross_gain.setZero();
  }

  // Eq. (9): J = ∂μGP/∂w(μw); Σz = diag σ² + JΣwJᵀ; Σwz = ΣwJᵀ, G = Jᵀ. Also the exact
  // moments at Σw = 0: the posterior, with G = Jᵀ the limit of (10d)'s gain.
  void taylor(const Eigen::Ref<const Vector>& mean, Result& out) {
    for (Index i = 0; i < nz_; ++i)
      posterior_.mean_gradient_and_variance(i, mean, out.mean[i], jacobian_t_.col(i),
                                            posterior_variance_[i]);
    // Coefficient-based products: D and nz are small, and they never touch the heap.
    cov_jacobian_t_.noalias() = input_cov_.lazyProduct(jacobian_t_);
    out.cross_cov = cov_jacobian_t_;
    out.cross_gain = jacobian_t_;
    out.cov.noalias() = jacobian_t_.transpose().lazyProduct(cov_jacobian_t_);
    out.cov.diagonal() += posterior_variance_;
  }

  // Σz symmetric PSD (rounding can break both in (10b,c) and in JΣwJᵀ), then the noise option.
  MomentStatus finish(Result& out, bool full_cov) {
    for (Index c = 0; c < nz_; ++c)
      for (Index r = 0; r < c; ++r)
        out.cov(r, c) = out.cov(c, r) = detail::half_sum(out.cov(r, c), out.cov(c, r));
    if constexpr (std::is_same_v<Scalar, double>) {
      if (full_cov && nz_ > 1) psd_.project(out.cov);
    }
    for (Index i = 0; i < nz_; ++i) {
      if (out.cov(i, i) < Scalar(0)) out.cov(i, i) = Scalar(0);
      if (noise_ == Noise::include) out.cov(i, i) += noise_variance_[i];
    }
    using std::isfinite;
    for (Index i = 0; i < nz_; ++i) {
      if (!isfinite(value_of(out.mean[i]))) return MomentStatus::numerical_failure;
      for (Index j = 0; j < nz_; ++j)
        if (!isfinite(value_of(out.cov(i, j)))) return MomentStatus::numerical_failure;
      for (Index d = 0; d < dim_; ++d)
        if (!isfinite(value_of(out.cross_cov(d, i))) || !isfinite(value_of(out.cross_gain(d, i))))
          return MomentStatus::numerical_failure;
    }
    return MomentStatus::success;
  }

  const Model* model_;
  Noise noise_;
  Index dim_, nz_;
  Posterior posterior_;                    // mean equivalence, Taylor, exact at Σw = 0
  detail::ExactMomentsTpl<Scalar> exact_;  // exact at Σw ≠ 0

  Matrix input_cov_;                // Σw, symmetrised (set by check_input)
  PsdCheck input_psd_;              // whether Σw is PSD
  bool input_cov_is_zero_ = false;  // Σw = 0 exactly
  PsdProjector psd_;                // nz × nz
  Vector noise_variance_;           // si²σv,i², in the units of z (nz)
  Vector posterior_variance_;       // σ²GP,i(μw) (nz)
  Matrix jacobian_t_;               // Jᵀ, D × nz
  Matrix cov_jacobian_t_;           // ΣwJᵀ, D × nz
  std::uint64_t revision_;          // the model's, as last precomputed
};

}  // namespace gpmpc
