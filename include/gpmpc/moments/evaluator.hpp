/// \file
/// MomentEvaluatorTpl: moments of z = g(w) at an uncertain input w ~ N(μw, Σw) for a
/// GpModelTpl, by mean equivalence, first-order Taylor (eq. (9)) or exact moment matching for
/// the SE kernel (eq. (10a)–(10h)). Conventions (orientation, noise, status): docs/conventions.md.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/moments/moments.hpp"
#include "gpmpc/moments/psd_projection.hpp"
#include "gpmpc/moments/vector_exp.hpp"

namespace gpmpc {

namespace detail {

/// The double value behind a scalar: identity for arithmetic types, `.value()` (recursively)
/// for automatic-differentiation scalars such as Eigen::AutoDiffScalar.
template <typename S>
double scalar_value(const S& s) {
  if constexpr (std::is_arithmetic_v<S>)
    return static_cast<double>(s);
  else
    return scalar_value(s.value());
}

/// Whether a scalar is exactly zero, value and (for AD scalars, recursively) every derivative.
template <typename S>
bool is_exactly_zero(const S& s) {
  if constexpr (std::is_arithmetic_v<S>) {
    return s == S(0);
  } else {
    if (!is_exactly_zero(s.value())) return false;
    for (Index k = 0; k < s.derivatives().size(); ++k)
      if (!is_exactly_zero(s.derivatives()[k])) return false;
    return true;
  }
}

/// Whether S is a first-order automatic-differentiation scalar: not arithmetic, with double
/// derivatives (Eigen::AutoDiffScalar<Vector of double>), as opposed to a nested one.
template <typename S, typename = void>
struct is_first_order_ad : std::false_type {};
template <typename S>
struct is_first_order_ad<S, std::void_t<typename S::DerType>>
    : std::is_same<typename S::DerType::Scalar, double> {};

}  // namespace detail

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
/// With `Scalar` an automatic-differentiation type (Eigen::AutoDiffScalar, built from
/// `model.cast<AD>()`), the same formulas are evaluated so μz, Σz, Σwz can be differentiated
/// w.r.t. μw and Σw; the input checks then look at the values only, and the eigenvalue
/// clipping of Σz (non-smooth, and a rounding safeguard only) is skipped. For a first-order
/// AD scalar the posterior at μw that mean equivalence and Taylor need (μ, ∂μ/∂w, σ²) is not
/// run on AD scalars: it is evaluated in double together with its derivatives in w — ∇μ, ∇²μ
/// (J = ∇μᵀ enters Σz and G) and ∇σ² — and chained into the scalar's derivatives,
///   μ̇ = ∇μᵀ μ̇w,   J̇ = ∇²μ μ̇w,   (σ²)˙ = ∇σ²ᵀ μ̇w,
/// which are the same first derivatives for O(N² + ND²) double operations per output instead
/// of O(N²) operations on AD scalars (each carrying every derivative: 12 for a QArm stage).
template <typename Scalar>
class MomentEvaluatorTpl {
 public:
  using Vector = VectorX<Scalar>;
  using Matrix = MatrixX<Scalar>;
  using Model = GpModelTpl<Scalar>;
  using Result = MomentsTpl<Scalar>;

  /// Columns of Qi,j built, exponentiated and reduced at a time, eq. (10f): Qi,j is never
  /// stored whole, so the working set (N × 32 doubles) stays in L1/L2 cache.
  static constexpr Index panel_width = 32;
  /// Input dimensions up to which plain loops replace Eigen products and (for double) the
  /// flat small-D layout of (10f) replaces the GEMM panels.
  static constexpr Index small_dim_max = 4;

  /// Keeps a reference to `model` (it must outlive the evaluator) and sizes every workspace.
  /// \param model  nz ≥ 1 outputs on a D-dimensional input; dictionaries may differ in size
  ///               (also 0: that output is its prior).
  /// \param noise  whether σv,i² is added to Σz,ii (the same for every method).
  /// \throws std::invalid_argument if the model has no output.
  explicit MomentEvaluatorTpl(const Model& model, Noise noise = Noise::exclude)
      : model_(&model),
        noise_(noise),
        dim_(model.input_dim()),
        nz_(model.output_dim()),
        input_eig_(dim_),
        llt_(dim_),
        psd_(nz_) {
    if (nz_ == 0) throw std::invalid_argument("MomentEvaluator: the GP model has no output");
    const Index n_max = model.max_dictionary_size();
    outputs_.resize(static_cast<std::size_t>(nz_));
    for (Index i = 0; i < nz_; ++i) {
      const auto& o = model.output(i);
      auto& od = outputs_[static_cast<std::size_t>(i)];
      const auto& ell = o.hyperparameters().lengthscales;
      od.lambda = ell.cwiseProduct(ell);
      od.inv_lambda = od.lambda.cwiseInverse();
      using std::log;
      od.log_det_lambda = Scalar(0);
      for (Index d = 0; d < dim_; ++d) od.log_det_lambda += log(od.lambda[d]);
      od.signal_variance = o.hyperparameters().signal_variance();
      od.log_signal_variance = log(od.signal_variance);
      od.noise_variance = o.noise_variance();
      od.prior_mean = o.prior_mean();
      od.output_scale = o.output_scale();
      od.scaled =
          !(detail::scalar_value(od.prior_mean) == 0 && detail::scalar_value(od.output_scale) == 1);
      od.inputs_t = o.inputs().transpose();
      if (fused_small_dim()) {
        od.inputs_n = o.inputs();
        od.zeta_n.resize(o.size(), dim_);
      }
      // (10b) as one reduction: βᵀQβ − Tr(K⁻¹Q) = −sum(Q ∘ (K⁻¹ − ββᵀ)) for symmetric Q.
      od.w = o.gram_inverse() - o.beta() * o.beta().transpose();
      od.zeta_t.resize(dim_, o.size());
      if constexpr (chains_posterior) {
        auto values = [](const auto& m) {
          return m.unaryExpr([](const Scalar& x) { return detail::scalar_value(x); }).eval();
        };
        od.value_inputs = values(o.inputs());
        od.value_chol = values(o.cholesky_lower());
        od.value_beta = values(o.beta());
        od.value_inv_lambda = values(od.inv_lambda);
        od.value_signal_variance = detail::scalar_value(od.signal_variance);
        od.value_prior_mean = detail::scalar_value(od.prior_mean);
        od.value_output_scale = detail::scalar_value(od.output_scale);
      }
    }
    if constexpr (chains_posterior) {
      expansion_.gradient.setZero(dim_);
      expansion_.variance_gradient.setZero(dim_);
      expansion_.hessian.setZero(dim_, dim_);
      chain_a_.setZero(n_max, dim_);
      chain_b_.setZero(n_max, dim_);
      chain_k_.setZero(n_max);
      chain_v_.setZero(n_max);
      mean_value_.setZero(dim_);
    }
    for (Index i = 0; i < nz_; ++i)
      for (Index j = i; j < nz_; ++j) {
        PairData p;
        p.i = i;
        p.j = j;
        const auto& a = outputs_[static_cast<std::size_t>(i)];
        const auto& b = outputs_[static_cast<std::size_t>(j)];
        using std::log;
        using std::sqrt;
        p.d.resize(dim_);
        for (Index d = 0; d < dim_; ++d) p.d[d] = sqrt(a.inv_lambda[d] + b.inv_lambda[d]);
        p.s_i = a.inv_lambda.cwiseQuotient(p.d);
        p.s_j = b.inv_lambda.cwiseQuotient(p.d);
        p.log_signal = log(a.signal_variance * b.signal_variance);
        if (fused_small_dim()) p.weights = fused_weights(p);
        pairs_.push_back(std::move(p));
      }

    sigma_.setZero(dim_, dim_);
    sigma_value_.setZero(dim_, dim_);
    m_dd_.setZero(dim_, dim_);
    c_dd_.setZero(dim_, dim_);
    h_dd_.setZero(dim_, dim_);
    p_dd_.setZero(dim_, dim_);
    v_d_.setZero(dim_);
    dn_a_.setZero(dim_, n_max);
    dn_b_.setZero(dim_, n_max);
    row_.setZero(n_max);
    col_.setZero(n_max);
    u_.setZero(n_max);
    q_.setZero(n_max);
    panel_.setZero(n_max, panel_width);
    if (fused_small_dim()) flat_.setZero(std::max(n_max, fused_run_max));
    var_work_.setZero(n_max);
    variance_.setZero(nz_);
    jt_.setZero(dim_, nz_);
    sj_.setZero(dim_, nz_);
  }

  /// Moments of z = g(w), w ~ N(mean, cov), by `method`, into `out`.
  ///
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
    if (out.mean.size() != nz_ || out.cov.rows() != nz_ || out.cov.cols() != nz_ ||
        out.cross_cov.rows() != dim_ || out.cross_cov.cols() != nz_ ||
        out.cross_gain.rows() != dim_ || out.cross_gain.cols() != nz_)
      out.resize(dim_, nz_);

    MomentStatus status = check_input(mean, cov);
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
          if (sigma_is_zero_)
            taylor(mean, out);
          else
            status = exact(mean, out);
          break;
      }
    }
    // Σz is diagonal by construction for mean equivalence and for Σw = 0: nothing to clip.
    const bool full_cov = method != MomentMethod::mean_equivalent && !sigma_is_zero_;
    if (status == MomentStatus::success) status = finish(out, full_cov);
    if (status != MomentStatus::success) {
      out.mean.setZero();
      out.cov.setZero();
      out.cross_cov.setZero();
      out.cross_gain.setZero();
    }
    return status;
  }

  /// A result sized for this model: mean nz, cov nz × nz, cross_cov and cross_gain D × nz.
  Result make_result() const { return Result(dim_, nz_); }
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
  static constexpr bool chains_posterior = detail::is_first_order_ad<Scalar>::value;

  struct OutputData {
    Vector lambda;          // Λi = diag(ℓi²)
    Vector inv_lambda;      // Λi⁻¹
    Scalar log_det_lambda;  // log det Λi
    Scalar signal_variance;
    Scalar log_signal_variance;
    Scalar noise_variance;  // si²σv,i², in the units of z
    Scalar prior_mean;      // mi
    Scalar output_scale;    // si
    bool scaled = false;    // (mi, si) ≠ (0, 1): the moments of gi are mapped onto zi
    Matrix inputs_t;        // D × N dictionary, one point per column (contiguous for GEMM)
    Matrix w;               // Wi = Ki⁻¹ − βiβiᵀ, N × N
    Matrix zeta_t;          // workspace: ζτ = xτ − μw, D × N
    Matrix inputs_n;  // N × D dictionary, one coordinate per column (fused small-D path only)
    Matrix zeta_n;    // workspace: ζᵀ, N × D (fused small-D path only)
    // Chained posterior (first-order AD only): the values of the dictionary (N × D), β, the
    // Cholesky factor of K, Λ⁻¹, σg², m and s.
    MatrixXd value_inputs, value_chol;
    VectorXd value_beta, value_inv_lambda;
    double value_signal_variance = 0, value_prior_mean = 0, value_output_scale = 1;
  };
  // The posterior of one output at a point with its derivatives in the point (chained path).
  struct PosteriorExpansion {
    double mean = 0, variance = 0;
    VectorXd gradient, variance_gradient;  // ∇μ, ∇σ² (D)
    MatrixXd hessian;                      // ∇²μ (D × D)
  };
  struct PairData {
    Index i = 0, j = 0;  // i ≤ j
    Vector d;            // Λij^{1/2} = (Λi⁻¹ + Λj⁻¹)^{1/2}
    Vector s_i, s_j;     // Λi⁻¹Λij^{-1/2}, Λj⁻¹Λij^{-1/2}
    Scalar log_signal;   // log(σg,i² σg,j²)
    Vector weights;      // fused small-D path only: see fused_weights()
  };

  [[noreturn]] void throw_size(const Eigen::Ref<const VectorX<Scalar>>& mean,
                               const Eigen::Ref<const MatrixX<Scalar>>& cov) const {
    throw std::invalid_argument("MomentEvaluator::evaluate: the model has input dimension " +
                                std::to_string(dim_) + " but the mean has size " +
                                std::to_string(mean.size()) + " and the covariance is " +
                                std::to_string(cov.rows()) + "x" + std::to_string(cov.cols()));
  }

  // Finite, symmetric within 1e-9 (relative), PSD within −1e-9·max(1, ‖Σw‖₂). Leaves the
  // symmetrised Σw in sigma_ (the formulas assume exact symmetry).
  MomentStatus check_input(const Eigen::Ref<const VectorX<Scalar>>& mean,
                           const Eigen::Ref<const MatrixX<Scalar>>& cov) {
    using std::abs;
    using std::isfinite;
    for (Index d = 0; d < dim_; ++d)
      if (!isfinite(detail::scalar_value(mean[d]))) return MomentStatus::input_not_finite;
    double max_abs = 0, max_asym = 0;
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < dim_; ++r) {
        const double v = detail::scalar_value(cov(r, c));
        if (!isfinite(v)) return MomentStatus::input_not_finite;
        max_abs = std::max(max_abs, abs(v));
        max_asym = std::max(max_asym, abs(v - detail::scalar_value(cov(c, r))));
      }
    if (max_asym > 1e-9 * max_abs) return MomentStatus::covariance_not_symmetric;
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < dim_; ++r) {
        const Scalar a = cov(r, c), b = cov(c, r);  // copies: AD may pad derivative vectors
        sigma_(r, c) = sum_half(a, b);
        sigma_value_(r, c) = detail::scalar_value(sigma_(r, c));
      }
    // With AD scalars the shortcut Σw = 0 would lose ∂/∂Σw (e.g. ∂μz/∂Σw = ½∇²μ ≠ 0): take it
    // only if the derivatives vanish too; (10) itself is well defined at Σw = 0 (M = I).
    sigma_is_zero_ = (max_abs == 0);
    if constexpr (!is_arithmetic) {
      for (Index c = 0; c < dim_ && sigma_is_zero_; ++c)
        for (Index r = 0; r < dim_ && sigma_is_zero_; ++r)
          sigma_is_zero_ = detail::is_exactly_zero(sigma_(r, c));
    }
    if (max_abs == 0) return MomentStatus::success;
    input_eig_.compute(sigma_value_, Eigen::EigenvaluesOnly);
    if (input_eig_.info() != Eigen::Success) return MomentStatus::numerical_failure;
    const auto& ev = input_eig_.eigenvalues();  // ascending
    const double norm = std::max(abs(ev[0]), abs(ev[dim_ - 1]));
    if (ev[0] < -1e-9 * std::max(1.0, norm)) return MomentStatus::covariance_not_psd;
    return MomentStatus::success;
  }

  // Mean equivalence: μz = μGP(μw), Σz = diag σ²GP(μw), Σwz = 0, G = 0.
  void posterior(const Eigen::Ref<const VectorX<Scalar>>& mean, Result& out) {
    for (Index i = 0; i < nz_; ++i) {
      if constexpr (chains_posterior) {
        expand_posterior(i, mean, /*with_hessian=*/false);
        out.mean[i] = chained(expansion_.mean, expansion_.gradient, mean);
        variance_[i] = chained(expansion_.variance, expansion_.variance_gradient, mean);
        continue;
      }
      const auto& o = model_->output(i);
      out.mean[i] = o.mean(mean);
      variance_[i] = o.variance(mean, Noise::exclude, var_work_.head(o.size()));
    }
    out.cov.setZero();
    out.cov.diagonal() = variance_;
    out.cross_cov.setZero();
    out.cross_gain.setZero();
  }

  // Eq. (9): J = ∂μGP/∂w(μw); Σz = diag σ² + JΣwJᵀ; Σwz = ΣwJᵀ, G = Jᵀ. Also the exact
  // moments at Σw = 0: the posterior, with G = Jᵀ the limit of (10d)'s gain.
  void taylor(const Eigen::Ref<const VectorX<Scalar>>& mean, Result& out) {
    for (Index i = 0; i < nz_; ++i) {
      if constexpr (chains_posterior) {
        expand_posterior(i, mean, /*with_hessian=*/true);
        out.mean[i] = chained(expansion_.mean, expansion_.gradient, mean);
        for (Index d = 0; d < dim_; ++d)
          jt_(d, i) = chained(expansion_.gradient[d], expansion_.hessian.row(d), mean);
        variance_[i] = chained(expansion_.variance, expansion_.variance_gradient, mean);
        continue;
      }
      const auto& o = model_->output(i);
      out.mean[i] = o.mean_and_gradient(mean, jt_.col(i));
      variance_[i] = o.variance(mean, Noise::exclude, var_work_.head(o.size()));
    }
    // Coefficient-based products: D and nz are small, and they never touch the heap.
    sj_.noalias() = sigma_.lazyProduct(jt_);
    out.cross_cov = sj_;
    out.cross_gain = jt_;
    out.cov.noalias() = jt_.transpose().lazyProduct(sj_);
    out.cov.diagonal() += variance_;
  }

  // The posterior of output i at the value w of μw, in double (chained path, class comment):
  // with aτ = Λ⁻¹(xτ − w), kτ = σg² exp(−½ (xτ − w)ᵀΛ⁻¹(xτ − w)) and cτ = βτkτ,
  //   μ = Σ cτ,  ∇μ = Σ cτ aτ,  ∇²μ = Σ cτ aτaτᵀ − (Σ cτ) Λ⁻¹,
  //   σ² = σg² − ‖L⁻¹k‖²,  ∇σ² = −2 Σ (K⁻¹k)τ kτ aτ   (K = LLᵀ),
  // of the normalised gi, then mapped onto zi = m + s·gi. A variance clamped at 0 against
  // rounding has no gradient.
  void expand_posterior(Index i, const Eigen::Ref<const VectorX<Scalar>>& mean, bool with_hessian) {
    const auto& od = outputs_[static_cast<std::size_t>(i)];
    const Index n = od.value_inputs.rows();
    PosteriorExpansion& e = expansion_;
    for (Index d = 0; d < dim_; ++d) mean_value_[d] = detail::scalar_value(mean[d]);
    auto a = chain_a_.topRows(n);
    auto k = chain_k_.head(n);
    for (Index d = 0; d < dim_; ++d)
      a.col(d) = (od.value_inputs.col(d).array() - mean_value_[d]) * od.value_inv_lambda[d];
    for (Index t = 0; t < n; ++t) {
      double sq = 0;
      for (Index d = 0; d < dim_; ++d) sq += a(t, d) * (od.value_inputs(t, d) - mean_value_[d]);
      k[t] = od.value_signal_variance * std::exp(-0.5 * sq);
    }
    auto c = chain_v_.head(n);
    c = od.value_beta.cwiseProduct(k);
    e.mean = c.sum();
    e.gradient.noalias() = a.transpose() * c;
    if (with_hessian) {
      auto ca = chain_b_.topRows(n);
      ca = c.asDiagonal() * a;
      e.hessian.noalias() = a.transpose() * ca;
      e.hessian.diagonal() -= e.mean * od.value_inv_lambda;
    }
    auto v = chain_v_.head(n);  // c is no longer needed
    v = k;
    od.value_chol.template triangularView<Eigen::Lower>().solveInPlace(v);
    e.variance = od.value_signal_variance - v.squaredNorm();
    if (e.variance <= 0) {
      e.variance = 0;
      e.variance_gradient.setZero();
    } else {
      od.value_chol.template triangularView<Eigen::Lower>().transpose().solveInPlace(v);  // K⁻¹k
      v.array() *= k.array();
      e.variance_gradient.noalias() = -2.0 * (a.transpose() * v);
    }
    if (od.scaled) {
      const double s = od.value_output_scale;
      e.mean = od.value_prior_mean + s * e.mean;
      e.gradient *= s;
      if (with_hessian) e.hessian *= s;
      e.variance *= s * s;
      e.variance_gradient *= s * s;
    }
  }

  // The AD scalar with value `value` and derivatives Σd gradient[d] · (derivatives of w[d]).
  // Entries of w without derivatives (constants) contribute nothing; if none has any, the
  // result is a constant too.
  template <typename Gradient>
  static Scalar chained(double value, const Gradient& gradient,
                        const Eigen::Ref<const VectorX<Scalar>>& w) {
    Index ns = 0;
    for (Index d = 0; d < w.size(); ++d) ns = std::max(ns, Index(w[d].derivatives().size()));
    Scalar out(value);
    if (ns == 0) return out;
    out.derivatives().setZero(ns);
    for (Index d = 0; d < w.size(); ++d)
      if (w[d].derivatives().size() == ns && gradient[d] != 0)
        out.derivatives() += gradient[d] * w[d].derivatives();
    return out;
  }

  // Eq. (10a)–(10h) for Σw ≠ 0.
  MomentStatus exact(const Eigen::Ref<const VectorX<Scalar>>& mean, Result& out) {
    using std::exp;
    using std::log;
    for (Index i = 0; i < nz_; ++i) {
      auto& od = outputs_[static_cast<std::size_t>(i)];
      const Index n = od.inputs_t.cols();
      od.zeta_t = od.inputs_t;
      od.zeta_t.colwise() -= mean;
      if (fused_small_dim()) {
        od.zeta_n = od.inputs_n;
        od.zeta_n.rowwise() -= mean.transpose();
      }
      if (n == 0) {  // the prior: E[g] = 0, Cov(w, g) = 0
        out.mean[i] = Scalar(0);
        out.cross_cov.col(i).setZero();
        out.cross_gain.col(i).setZero();
        continue;
      }
      // (10a,e) with the Cholesky factor of Σw + Λi (SPD even for singular Σw):
      // det(ΣwΛi⁻¹ + I) = det(Σw + Λi)/det Λi, ζᵀ(Σw + Λi)⁻¹ζ = ‖L⁻¹ζ‖².
      m_dd_ = sigma_;
      m_dd_.diagonal() += od.lambda;
      llt_.compute(m_dd_);
      if (llt_.info() != Eigen::Success) return MomentStatus::covariance_not_psd;
      Scalar log_det = llt_.matrixLLT().diagonal().array().log().sum();
      log_det *= Scalar(2);
      log_det -= od.log_det_lambda;
      auto y = dn_a_.leftCols(n);
      y = od.zeta_t;
      llt_.matrixL().solveInPlace(y);
      log_det *= Scalar(0.5);
      const Scalar log_c = od.log_signal_variance - log_det;  // log of σ² det(·)^(−½)
      if constexpr (std::is_same_v<Scalar, double>) {
        q_.head(n) = -0.5 * y.colwise().squaredNorm().transpose();
        detail::exp_shifted_inplace(q_.data(), log_c, n);
      } else {
        q_.head(n) = (log_c - Scalar(0.5) * y.colwise().squaredNorm().transpose().array()).exp();
      }
      const auto& beta = model_->output(i).beta();
      q_.head(n).array() *= beta.array();  // now βτ qτ
      out.mean[i] = q_.head(n).sum();
      // (10d): Σwz[:, i] = Σw (Σw + Λi)⁻¹ Σ_τ βτ qτ ζτ.
      v_d_.noalias() = od.zeta_t * q_.head(n);
      llt_.solveInPlace(v_d_);
      out.cross_gain.col(i) = v_d_;
      out.cross_cov.col(i).noalias() = sigma_.lazyProduct(v_d_);
    }
    for (const auto& p : pairs_) {
      Scalar s(0);
      if (!pair_reduction(p, s)) return MomentStatus::covariance_not_psd;
      const Index i = p.i, j = p.j;
      Scalar mm = out.mean[i];
      mm *= out.mean[j];
      if (i == j) {  // (10b), with s = sum(Qii ∘ Wi)
        Scalar v = outputs_[static_cast<std::size_t>(i)].signal_variance;
        v -= mm;
        v -= s;
        out.cov(i, i) = v;
      } else {  // (10c), with s = βiᵀ Qij βj
        s -= mm;
        out.cov(i, j) = s;
        out.cov(j, i) = s;
      }
    }
    map_scaled_outputs(out);
    return MomentStatus::success;
  }

  // The moments of z from those of g (class comment) for the outputs with a prior mean or
  // scale: row and column i of Σ scaled by si scale Σii by si² and Σij by si sj. In steps on
  // copies, as in sum_half().
  void map_scaled_outputs(Result& out) const {
    for (Index i = 0; i < nz_; ++i) {
      const auto& od = outputs_[static_cast<std::size_t>(i)];
      if (!od.scaled) continue;
      Scalar s = od.output_scale, m = od.prior_mean;
      out.mean[i] *= s;
      out.mean[i] += m;
      for (Index d = 0; d < dim_; ++d) {
        out.cross_cov(d, i) *= s;
        out.cross_gain(d, i) *= s;
      }
      for (Index j = 0; j < nz_; ++j) {
        out.cov(i, j) *= s;
        out.cov(j, i) *= s;
      }
    }
  }

  // One output pair of (10f,g), fused: builds Qij panel by panel (GEMM, exp), reduces each
  // panel at once and never stores Qij. Returns sum(Qii ∘ Wi) for i = j, βiᵀQijβj otherwise.
  bool pair_reduction(const PairData& p, Scalar& result) {
    using std::log;
    const auto& a = outputs_[static_cast<std::size_t>(p.i)];
    const auto& b = outputs_[static_cast<std::size_t>(p.j)];
    const Index ni = a.inputs_t.cols(), nj = b.inputs_t.cols();
    result = Scalar(0);
    if (ni == 0 || nj == 0) return true;  // Qij has no entry

    // Symmetric forms with D = Λij^{1/2}, M = DΣwD + I (SPD): det Rij = det M and
    // Rij⁻¹Σw = D⁻¹GD⁻¹ with G = I − M⁻¹ = M⁻¹(DΣwD), so no inverse of Σw is needed.
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < dim_; ++r) c_dd_(r, c) = p.d[r] * sigma_(r, c) * p.d[c];
    m_dd_ = c_dd_;
    m_dd_.diagonal().array() += Scalar(1);
    llt_.compute(m_dd_);
    if (llt_.info() != Eigen::Success) return false;
    Scalar half_log_det_m = llt_.matrixLLT().diagonal().array().log().sum();
    llt_.solveInPlace(c_dd_);  // G = M⁻¹(DΣwD), symmetric up to rounding
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < c; ++r) c_dd_(r, c) = c_dd_(c, r) = sum_half(c_dd_(r, c), c_dd_(c, r));
    const auto& g = c_dd_;

    // Exponent of (10f) = row(τ) + col(τ') + ζτᵀ Hij ζτ', with ξ of (10h) expanded:
    // Hij = Λi⁻¹ Rij⁻¹Σw Λj⁻¹, row(τ) = log(σi²σj²) − ½log det M + ½ζτᵀ(Hii − Λi⁻¹)ζτ,
    // col(τ') = ½ζτ'ᵀ(Hjj − Λj⁻¹)ζτ'. Every Q entry is ≤ σi²σj², so the sum does not overflow.
    const Scalar log_c = p.log_signal - half_log_det_m;
    auto half_quadratic = [&](const Vector& s, const OutputData& od, Eigen::Ref<Vector> term) {
      const Index n = od.zeta_t.cols();
      for (Index c = 0; c < dim_; ++c)
        for (Index r = 0; r < dim_; ++r) p_dd_(r, c) = s[r] * g(r, c) * s[c];
      p_dd_.diagonal() -= od.inv_lambda;
      auto pz = dn_a_.leftCols(n);
      multiply(pz, p_dd_, od.zeta_t);
      if (dim_ <= small_dim_max) {  // a column-wise reduction of D ≤ 4 rows: plain loops
        for (Index t = 0; t < n; ++t) {
          Scalar sum = od.zeta_t(0, t) * pz(0, t);
          for (Index d = 1; d < dim_; ++d) sum += od.zeta_t(d, t) * pz(d, t);
          term[t] = Scalar(0.5) * sum;
        }
      } else {
        term = Scalar(0.5) * (od.zeta_t.array() * pz.array()).colwise().sum().transpose();
      }
    };
    half_quadratic(p.s_i, a, col_.head(ni));
    row_.head(ni) = col_.head(ni).array() + log_c;
    if (p.i != p.j) half_quadratic(p.s_j, b, col_.head(nj));
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < dim_; ++r) h_dd_(r, c) = p.s_i[r] * g(r, c) * p.s_j[c];
    auto hz = dn_b_.leftCols(nj);
    multiply(hz, h_dd_, b.zeta_t);

    if (fused_small_dim()) {
      fused_pair_reduction(p, a, hz, result);
      return true;
    }
    if (p.i == p.j) {
      // Qii is symmetric: for each column panel build only the rows from the panel's first
      // column down. (10b) needs sum(Qii ∘ Wi) with Wi symmetric too: entries below the
      // diagonal count twice.
      const auto& w = a.w;
      for (Index c0 = 0; c0 < ni; c0 += panel_width) {
        const Index nc = std::min(panel_width, ni - c0), nr = ni - c0;
        auto e = panel_.topLeftCorner(nr, nc);
        multiply(e, a.zeta_t.middleCols(c0, nr).transpose(), hz.middleCols(c0, nc));
        if constexpr (std::is_same_v<Scalar, double>) {
          // Column k of the panel is column c = c0 + k of Qii: exponentiate rows c.. only.
          for (Index k = 0; k < nc; ++k) {
            const Index c = c0 + k, len = ni - c;
            double* col = e.col(k).data() + k;
            detail::exp_of_sum_inplace(col, row_.data() + c, col_[c], len);
            const double lower = Eigen::Map<const VectorXd>(col, len).dot(w.col(c).tail(len));
            result += 2 * lower - col[0] * w(c, c);
          }
        } else {
          e = ((e.array().colwise() + row_.segment(c0, nr).array()).rowwise() +
               col_.segment(c0, nc).transpose().array())
                  .exp()
                  .matrix();
          Scalar all = (e.array() * w.block(c0, c0, nr, nc).array()).sum();
          const Scalar diag_block = (e.topRows(nc).array() * w.block(c0, c0, nc, nc).array()).sum();
          all *= Scalar(2);
          all -= diag_block;
          result += all;
        }
      }
    } else {
      const auto& beta_i = model_->output(p.i).beta();
      const auto& beta_j = model_->output(p.j).beta();
      auto u = u_.head(ni);
      u.setZero();
      for (Index c0 = 0; c0 < nj; c0 += panel_width) {
        const Index nc = std::min(panel_width, nj - c0);
        auto e = panel_.topLeftCorner(ni, nc);
        multiply(e, a.zeta_t.transpose(), hz.middleCols(c0, nc));
        if constexpr (std::is_same_v<Scalar, double>) {
          for (Index k = 0; k < nc; ++k)
            detail::exp_of_sum_inplace(e.col(k).data(), row_.data(), col_[c0 + k], ni);
        } else {
          e = ((e.array().colwise() + row_.head(ni).array()).rowwise() +
               col_.segment(c0, nc).transpose().array())
                  .exp()
                  .matrix();
        }
        u.noalias() += e * beta_j.segment(c0, nc);  // βiᵀQijβj = βiᵀ(Σ_panels Qij,panel βj,panel)
      }
      result = beta_i.dot(u);
    }
    return true;
  }

  // The Van der Pol-sized case (D ≤ small_dim_max, double): with so short an inner dimension
  // a GEMM panel costs more than the exponentials, and the columns of Qii's lower triangle
  // are too short to keep a SIMD exp busy (~35 cycles of latency each). So the exponents of
  // (10f) are laid out flat — Qii's lower triangle column by column, or Qij whole, the cross
  // term ζτᵀHijζτ' as D axpys over contiguous ζ columns — exponentiated in long runs, and
  // reduced by one dot product with the pair's constant weights, stored in the same order.
  static constexpr Index fused_run_max = 4096;
  bool fused_small_dim() const { return std::is_same_v<Scalar, double> && dim_ <= small_dim_max; }

  // The weights of the flat layout: 2Wi below the diagonal and Wi on it (sum(Qii ∘ Wi)), or
  // βiβjᵀ column by column (βiᵀQijβj).
  Vector fused_weights(const PairData& p) const {
    const auto& beta_i = model_->output(p.i).beta();
    const auto& beta_j = model_->output(p.j).beta();
    const Index ni = beta_i.size(), nj = beta_j.size();
    if (p.i != p.j) {
      Vector weights(ni * nj);
      for (Index c = 0; c < nj; ++c) weights.segment(c * ni, ni) = beta_j[c] * beta_i;
      return weights;
    }
    const auto& w = outputs_[static_cast<std::size_t>(p.i)].w;
    Vector weights(ni * (ni + 1) / 2);
    for (Index c = 0, k = 0; c < ni; ++c)
      for (Index r = c; r < ni; ++r, ++k) weights[k] = r == c ? w(c, c) : 2 * w(r, c);
    return weights;
  }

  template <typename Hz>
  void fused_pair_reduction(const PairData& p, const OutputData& a, const Hz& hz, Scalar& result) {
    const Index ni = a.zeta_n.rows(), nj = hz.cols();
    Index filled = 0, reduced = 0;  // entries waiting in flat_; entries already reduced
    auto flush = [&] {
      if constexpr (std::is_same_v<Scalar, double>)
        detail::exp_shifted_inplace(flat_.data(), 0.0, filled);
      result += flat_.head(filled).dot(p.weights.segment(reduced, filled));
      reduced += filled;
      filled = 0;
    };
    for (Index c = 0; c < nj; ++c) {
      const Index first = p.i == p.j ? c : 0, len = ni - first;
      if (filled + len > flat_.size()) flush();
      // Plain loops: a column can be a few entries, where Eigen's per-expression set-up
      // (alignment peeling, size dispatch) costs more than the adds themselves.
      Scalar* __restrict run = flat_.data() + filled;
      const Scalar* __restrict row = row_.data() + first;
      const Scalar col = col_[c];
      for (Index r = 0; r < len; ++r) run[r] = row[r] + col;
      for (Index d = 0; d < dim_; ++d) {
        const Scalar h = hz(d, c);
        const Scalar* __restrict zeta = a.zeta_n.col(d).data() + first;
        for (Index r = 0; r < len; ++r) run[r] += h * zeta[r];
      }
      filled += len;
    }
    flush();
  }

  // dst = lhs · rhs. With a short inner dimension (small D) Eigen's GEMM, and even its lazy
  // coefficient-wise product, spend more time dispatching than computing: plain loops there.
  template <typename Dst, typename Lhs, typename Rhs>
  static void multiply(Dst& dst, const Lhs& lhs, const Rhs& rhs) {
    const Index inner = lhs.cols();
    if (inner > small_dim_max) {
      dst.noalias() = lhs * rhs;
      return;
    }
    for (Index c = 0; c < rhs.cols(); ++c)
      for (Index r = 0; r < lhs.rows(); ++r) {
        Scalar sum = lhs(r, 0) * rhs(0, c);
        for (Index k = 1; k < inner; ++k) sum += lhs(r, k) * rhs(k, c);
        dst(r, c) = sum;
      }
  }

  // Σz symmetric PSD (rounding can break both in (10b,c) and in JΣwJᵀ), then the noise option.
  MomentStatus finish(Result& out, bool full_cov) {
    for (Index c = 0; c < nz_; ++c)
      for (Index r = 0; r < c; ++r)
        out.cov(r, c) = out.cov(c, r) = sum_half(out.cov(r, c), out.cov(c, r));
    if constexpr (std::is_same_v<Scalar, double>) {
      if (full_cov && nz_ > 1) psd_.project(out.cov);
    }
    for (Index i = 0; i < nz_; ++i) {
      if (out.cov(i, i) < Scalar(0)) out.cov(i, i) = Scalar(0);
      if (noise_ == Noise::include)
        out.cov(i, i) += outputs_[static_cast<std::size_t>(i)].noise_variance;
    }
    using std::isfinite;
    for (Index i = 0; i < nz_; ++i) {
      if (!isfinite(detail::scalar_value(out.mean[i]))) return MomentStatus::numerical_failure;
      for (Index j = 0; j < nz_; ++j)
        if (!isfinite(detail::scalar_value(out.cov(i, j)))) return MomentStatus::numerical_failure;
      for (Index d = 0; d < dim_; ++d)
        if (!isfinite(detail::scalar_value(out.cross_cov(d, i))) ||
            !isfinite(detail::scalar_value(out.cross_gain(d, i))))
          return MomentStatus::numerical_failure;
    }
    return MomentStatus::success;
  }

  // ½(a + b) in steps on plain scalars. With AD scalars, an expression mixing a constant (no
  // derivatives) and a variable inside a larger expression trips Eigen::AutoDiffScalar; plain
  // operands are made coherent automatically.
  static Scalar sum_half(const Scalar& a, const Scalar& b) {
    Scalar s = a;
    s += b;
    s *= Scalar(0.5);
    return s;
  }

  const Model* model_;
  Noise noise_;
  Index dim_, nz_;
  std::vector<OutputData> outputs_;
  std::vector<PairData> pairs_;

  // Workspaces, sized at construction.
  Matrix sigma_;                                       // symmetrised Σw
  MatrixXd sigma_value_;                               // its values, for the PSD check
  bool sigma_is_zero_ = false;                         // Σw = 0 exactly
  Eigen::SelfAdjointEigenSolver<MatrixXd> input_eig_;  // eigenvalues only: no allocation
  Eigen::LLT<Matrix> llt_;
  PsdProjector psd_;                  // nz × nz
  Matrix m_dd_, c_dd_, h_dd_, p_dd_;  // D × D
  Vector v_d_;                        // D
  Matrix dn_a_, dn_b_;                // D × max N
  Vector row_, col_, u_, q_;          // max N
  Matrix panel_;                      // max N × panel_width
  Vector flat_;                       // fused small-D path: exponents, then Q entries
  Vector var_work_;                   // max N
  Vector variance_;                   // nz
  Matrix jt_, sj_;                    // D × nz: Jᵀ and ΣwJᵀ
  // Chained posterior (first-order AD only): see expand_posterior().
  PosteriorExpansion expansion_;
  MatrixXd chain_a_, chain_b_;  // max N × D: aτ, cτaτ
  VectorXd chain_k_, chain_v_;  // max N: k, then c or L⁻¹k, K⁻¹k
  VectorXd mean_value_;         // D
};

}  // namespace gpmpc
