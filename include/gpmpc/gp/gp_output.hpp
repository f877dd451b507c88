/// \file
/// One scalar GP output: SE-ARD kernel, its own dictionary, eq. (5), with an optional constant
/// prior mean and output scale (z = m + s·g, OutputScalingTpl).
#pragma once

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

#include "gpmpc/gp/se_ard_kernel.hpp"

namespace gpmpc {

class OnlineGpOutput;

/// The largest cond(K) of a Gram matrix that the model loader accepts (GpOutputTpl::
/// gram_condition()): beyond it the rounding of the posterior variance, N ε cond(K) σg²,
/// exceeds about 1e-3 σg² (docs/method.md §3).
inline constexpr double kMaxGramCondition = 1e13;

/// The jitter added to the diagonal of Kuu, relative to the prior variance: Kuu + ε σg² I with
/// ε = kInducingJitter. Inducing inputs that nearly coincide (as optimisation may move them)
/// make Kuu singular to rounding; the jitter bounds cond(Kuu + εσg²I) by 1 + M/ε, which keeps
/// its Cholesky factorisation well defined for M up to about 1e5. It changes the model by
/// O(ε σg²) in every covariance, far below any noise variance the training admits (σv² ≥
/// (1e-3·s)², TrainingSettings::min_noise_ratio). Being relative to σg², it scales with the
/// kernel, so ∂/∂ log σg of Kuu + jitter is exactly 2(Kuu + jitter).
inline constexpr double kInducingJitter = 1e-8;

/// The Gaussian posterior u ~ N(mean, cov_cholesky · cov_choleskyᵀ) of the values u = g(U) of
/// a sparse GP at its M inducing inputs U, in the normalised units of g: the form VFE, FITC and
/// SVGP posteriors share (docs/model-format.md, "Sparse outputs").
template <typename Scalar>
struct InducingPosteriorTpl {
  VectorX<Scalar> mean;          ///< m, size M.
  MatrixX<Scalar> cov_cholesky;  ///< L_S, M × M lower triangular, S = L_S L_Sᵀ.
};

/// The affine map from the normalised GP g to an output z = m + s·g, with a constant prior
/// mean m and an output scale s > 0. The SE-ARD GP g (σg, ℓ, σv and the targets Zτ) lives in
/// normalised units: the targets are Zτ = (yτ − m)/s for measurements yτ of z. Hence the prior
/// of z is N(m, s²σg²), its noise variance is s²σv², and the posterior moments of z are those
/// of g shifted by m and scaled by s (variances by s²). This is scikit-learn's `normalize_y`
/// (m, s = the training targets' mean and standard deviation) and GPyTorch's `ConstantMean`
/// (s = 1); docs/model-format.md. The default (m = 0, s = 1) is the zero-mean GP g itself.
template <typename Scalar>
struct OutputScalingTpl {
  Scalar prior_mean{0};    ///< m: the prior mean of z, in the units of z.
  Scalar output_scale{1};  ///< s > 0: the scale of z per unit of g.

  /// Throws std::invalid_argument naming the offending field when a value is not usable: m
  /// not finite, s not finite and > 0, or s²·`variance` (the largest variance of g, σg² + σv²)
  /// overflowing a double. `where` prefixes the message (e.g. "output 2").
  void validate(double variance, const std::string& where = "") const {
    const std::string prefix = where.empty() ? std::string() : where + ": ";
    using std::isfinite;
    if (!isfinite(value_of(prior_mean)))
      throw std::invalid_argument(prefix + "prior_mean must be finite");
    const double s = value_of(output_scale);
    if (!(isfinite(s) && s > 0))
      throw std::invalid_argument(prefix + "output_scale must be finite and > 0");
    if (!isfinite(variance))
      throw std::invalid_argument(prefix + "signal_std^2 + noise_std^2 overflows");
    if (!isfinite(s * s * variance))
      throw std::invalid_argument(prefix +
                                  "output_scale^2 * (signal_std^2 + noise_std^2) overflows");
  }

  /// The scaling converted to NewScalar.
  template <typename NewScalar>
  OutputScalingTpl<NewScalar> cast() const {
    return {NewScalar(prior_mean), NewScalar(output_scale)};
  }
};

/// A scalar Gaussian-process posterior, eq. (5), of an output z = m + s·g (OutputScalingTpl):
/// g has μg(w) = k(w)ᵀβ, β = K⁻¹Z, σg²(w) = κ(w,w) − k(w)ᵀK⁻¹k(w), with K = [κ(xτ, xτ')]
/// including σv² on its diagonal, and z has mean m + s·μg(w) and variance s²σg²(w). The
/// kernel, K, β, K⁻¹ and the targets are those of g (normalised units).
///
/// The dictionary (the points xτ, one per row of `inputs()`) is given at construction; the
/// Cholesky factor of K, β and K⁻¹ are computed once there. Evaluation never allocates and is
/// templated on the input's scalar so automatic differentiation passes through it; `cast()`
/// gives the same posterior in another scalar type (the data become constants).
/// A GP with an empty dictionary is the prior: μ = m, σ² = s²σg² (+ s²σv²).
///
/// A sparse output (the second constructor) has M inducing inputs U in place of the dictionary
/// and the posterior u ~ N(m, S) of its values (InducingPosteriorTpl): μg(w) = k(w)ᵀβ with
/// β = Kuu⁻¹m, σg²(w) = κ(w,w) − k(w)ᵀQk(w) with Q = Kuu⁻¹ − Kuu⁻¹SKuu⁻¹, k(w) = κ(w, U). Every
/// consumer reads it through the same accessors: inputs() are U, beta() is β, gram_inverse()
/// is Q (the weight (10b) of the exact moments) and cholesky_lower() the factor L of
/// Kuu + kInducingJitter·σg²·I, with σg² − k(w)ᵀQk(w) = σg² − ‖v‖² + ‖Rv‖², v = L⁻¹k(w),
/// R = inducing_factor() (empty for a full GP).
///
/// Storage is sized for a capacity ≥ N, N by default. reserve() enlarges it at setup, so that
/// OnlineGpOutput::copy_to() can later rewrite the dictionary in place, without allocation, as
/// long as it holds at most capacity() points (docs/online.md). The accessors of the data
/// therefore return views (Eigen blocks) of the leading N rows and columns: take them as
/// `const auto&`, an Eigen::Ref or an Eigen expression argument; binding one to a
/// `const MatrixXd&` copies it.
template <typename Scalar>
class GpOutputTpl {
 public:
  using Vector = VectorX<Scalar>;                           ///< Vector of the scalar type.
  using Matrix = MatrixX<Scalar>;                           ///< Matrix of the scalar type.
  using RowMatrix = RowMatrixX<Scalar>;                     ///< One training point per row.
  using Hyperparameters = SeArdHyperparametersTpl<Scalar>;  ///< Its kernel's parameters.

  GpOutputTpl() = default;

  /// \param hyper   hyperparameters; validated.
  /// \param inputs  N × D dictionary inputs, one point per row (N may be 0).
  /// \param targets N targets Zτ of g (normalised: (yτ − m)/s).
  /// \param scaling prior mean m and output scale s of z = m + s·g; validated.
  /// \throws std::invalid_argument on sizes that disagree, non-finite data, or a Gram matrix
  ///         that is not positive definite (a noise_std of zero on repeated points).
  GpOutputTpl(Hyperparameters hyper, RowMatrix inputs, Vector targets,
              OutputScalingTpl<Scalar> scaling = {})
      : hyper_(std::move(hyper)),
        scaling_(std::move(scaling)),
        inputs_(std::move(inputs)),
        targets_(std::move(targets)) {
    hyper_.validate();
    scaling_.validate(value_of(hyper_.signal_variance()) + value_of(hyper_.noise_variance()));
    if (inputs_.rows() > 0 && inputs_.cols() != hyper_.input_dim())
      throw std::invalid_argument("inputs have " + std::to_string(inputs_.cols()) +
                                  " columns but lengthscales has " +
                                  std::to_string(hyper_.input_dim()) + " entries");
    if (targets_.size() != inputs_.rows())
      throw std::invalid_argument("inputs has " + std::to_string(inputs_.rows()) +
                                  " rows but targets has " + std::to_string(targets_.size()) +
                                  " entries");
    if (inputs_.rows() == 0) inputs_.resize(0, hyper_.input_dim());
    if (!inputs_.allFinite()) throw std::invalid_argument("inputs contain NaN or Inf");
    if (!targets_.allFinite()) throw std::invalid_argument("targets contain NaN or Inf");
    size_ = inputs_.rows();
    factorize();
  }

  /// A sparse output on M inducing inputs.
  /// \param hyper     hyperparameters; validated. σv is the noise of the measurements the
  ///                  posterior was fitted to (added by Noise::include).
  /// \param inducing  M × D inducing inputs U, one per row (M ≥ 1).
  /// \param posterior u ~ N(m, L_S L_Sᵀ): m of size M, L_S M × M lower triangular (the entries
  ///                  above its diagonal must be 0) with a diagonal ≥ 0.
  /// \param scaling   prior mean m and output scale s of z = m + s·g; validated.
  /// \throws std::invalid_argument on sizes that disagree, non-finite data, an L_S that is
  ///         not lower triangular, or a Kuu that the jitter does not make positive definite.
  GpOutputTpl(Hyperparameters hyper, RowMatrix inducing, InducingPosteriorTpl<Scalar> posterior,
              OutputScalingTpl<Scalar> scaling = {})
      : hyper_(std::move(hyper)),
        scaling_(std::move(scaling)),
        inputs_(std::move(inducing)),
        targets_(std::move(posterior.mean)),
        inducing_cov_cholesky_(std::move(posterior.cov_cholesky)),
        sparse_(true) {
    hyper_.validate();
    scaling_.validate(value_of(hyper_.signal_variance()) + value_of(hyper_.noise_variance()));
    const Index m = inputs_.rows();
    if (m == 0) throw std::invalid_argument("a sparse output needs at least one inducing input");
    if (inputs_.cols() != hyper_.input_dim())
      throw std::invalid_argument("inducing inputs have " + std::to_string(inputs_.cols()) +
                                  " columns but lengthscales has " +
                                  std::to_string(hyper_.input_dim()) + " entries");
    if (targets_.size() != m)
      throw std::invalid_argument("the inducing mean has " + std::to_string(targets_.size()) +
                                  " entries for " + std::to_string(m) + " inducing inputs");
    if (inducing_cov_cholesky_.rows() != m || inducing_cov_cholesky_.cols() != m)
      throw std::invalid_argument("the inducing covariance factor must be " + std::to_string(m) +
                                  " x " + std::to_string(m));
    if (!inputs_.allFinite()) throw std::invalid_argument("inducing inputs contain NaN or Inf");
    if (!targets_.allFinite()) throw std::invalid_argument("the inducing mean contains NaN or Inf");
    if (!inducing_cov_cholesky_.allFinite())
      throw std::invalid_argument("the inducing covariance factor contains NaN or Inf");
    for (Index c = 0; c < m; ++c) {
      if (value_of(inducing_cov_cholesky_(c, c)) < 0)
        throw std::invalid_argument("the inducing covariance factor has a negative diagonal entry");
      for (Index r = 0; r < c; ++r)
        if (value_of(inducing_cov_cholesky_(r, c)) != 0)
          throw std::invalid_argument("the inducing covariance factor must be lower triangular");
    }
    size_ = m;
    factorize_inducing();
  }

  /// Enlarges the storage to hold `capacity` points (nothing changes if it already does); the
  /// posterior is unchanged. Allocates: setup only, before the evaluators or propagators that
  /// read this output are built (their buffers are sized for the capacity they see).
  /// \throws std::invalid_argument if capacity < size().
  void reserve(Index capacity) {
    if (capacity < size_)
      throw std::invalid_argument("GpOutput::reserve: capacity " + std::to_string(capacity) +
                                  " is below the dictionary size " + std::to_string(size_));
    if (capacity <= this->capacity()) return;
    if (sparse_)
      throw std::invalid_argument("GpOutput::reserve: a sparse output's inducing inputs are fixed");
    const Index n = size_;
    RowMatrix inputs = RowMatrix::Zero(capacity, input_dim());
    Vector targets = Vector::Zero(capacity), beta = Vector::Zero(capacity);
    Matrix chol = Matrix::Zero(capacity, capacity), inverse = Matrix::Zero(capacity, capacity);
    inputs.topRows(n) = this->inputs();
    targets.head(n) = this->targets();
    beta.head(n) = this->beta();
    chol.topLeftCorner(n, n) = cholesky_lower();
    inverse.topLeftCorner(n, n) = gram_inverse();
    inputs_.swap(inputs);
    targets_.swap(targets);
    beta_.swap(beta);
    chol_lower_.swap(chol);
    gram_inverse_.swap(inverse);
  }

  Index size() const { return size_; }                    ///< N, the dictionary size.
  Index capacity() const { return inputs_.rows(); }       ///< The largest N storage holds.
  Index input_dim() const { return hyper_.input_dim(); }  ///< D.
  /// The kernel hyperparameters of g (normalised units).
  const Hyperparameters& hyperparameters() const { return hyper_; }
  const OutputScalingTpl<Scalar>& scaling() const { return scaling_; }  ///< m and s.
  Scalar prior_mean() const { return scaling_.prior_mean; }             ///< m.
  Scalar output_scale() const { return scaling_.output_scale; }         ///< s.
  /// s²σv², the noise variance of z (added by Noise::include).
  Scalar noise_variance() const { return scaled_variance(hyper_.noise_variance()); }
  /// N × D dictionary points, one per row (a view).
  auto inputs() const { return inputs_.topRows(size_); }
  auto targets() const { return targets_.head(size_); }  ///< N targets of g (a view).
  auto beta() const { return beta_.head(size_); }        ///< β = K⁻¹Z, N (a view).
  /// L with K = LLᵀ, N × N (a view; zero above the diagonal).
  auto cholesky_lower() const { return chol_lower_.topLeftCorner(size_, size_); }
  /// K⁻¹, N × N (a view; used by (10b)); Q = Kuu⁻¹ − Kuu⁻¹SKuu⁻¹ for a sparse output.
  auto gram_inverse() const { return gram_inverse_.topLeftCorner(size_, size_); }
  /// Whether the output is sparse: inducing inputs with a posterior of their values.
  bool sparse() const { return sparse_; }
  /// A sparse output's posterior u ~ N(m, L_S L_Sᵀ) of its inducing values, as constructed;
  /// for a full GP the mean is its targets and the factor is empty.
  InducingPosteriorTpl<Scalar> inducing_posterior() const {
    return {targets_.head(size_), inducing_cov_cholesky_};
  }
  /// R with k(w)ᵀQk(w) = ‖v‖² − ‖Rv‖², v = L⁻¹k(w) (M × M, upper triangular); 0 × 0 for a
  /// full GP, whose term is absent.
  const Matrix& inducing_factor() const { return inducing_factor_; }
  /// ‖R v‖² for v = L⁻¹k(w) (size M): what a sparse output adds back to σg² − ‖v‖² (a full
  /// GP has no such term: call it for sparse() outputs). O(M²); does not allocate.
  template <typename Derived>
  typename Derived::Scalar inducing_correction(const Eigen::MatrixBase<Derived>& v) const {
    using S = typename Derived::Scalar;
    S sum(0);
    if (!sparse_) return sum;
    for (Index r = 0; r < size_; ++r) {
      S row(0);
      for (Index c = r; c < size_; ++c) row += inducing_factor_(r, c) * v[c];
      sum += row * row;
    }
    return sum;
  }

  /// cond₁(K) = ‖K‖₁‖K⁻¹‖₁ of the Gram matrix K = K_se + σv²I of the dictionary (1 without
  /// one): the factor by which rounding is amplified in the posterior and its moments
  /// (docs/method.md §3). N ε cond(K) σg² bounds the rounding of the point variance, and
  /// model files beyond kMaxGramCondition are refused. O(N²D), for setup and reports.
  /// For a sparse output, cond₁ of Kuu + kInducingJitter·σg²·I, which it factorises.
  double gram_condition() const {
    if (size_ == 0) return 1;
    const double diagonal = sparse_ ? kInducingJitter * value_of(hyper_.signal_variance())
                                    : value_of(hyper_.noise_variance());
    double k_norm = 0, inverse_norm = 0;
    for (Index c = 0; c < size_; ++c) {
      double k_column = 0, inverse_column = 0;
      for (Index r = 0; r < size_; ++r) {
        k_column += value_of(se_ard_kernel(hyper_, inputs_.row(r), inputs_.row(c)));
        inverse_column += std::abs(value_of(gram_inverse_(r, c)));
      }
      k_norm = std::max(k_norm, k_column + diagonal);
      inverse_norm = std::max(inverse_norm, inverse_column);
    }
    return k_norm * (sparse_ ? inducing_inverse_norm_ : inverse_norm);
  }
  /// ‖(Kuu + kInducingJitter·σg²·I)⁻¹‖₁ of a sparse output, 0 for a full GP: the rounding of
  /// v = L⁻¹k(w) grows with it where ‖Q‖₁ is smaller.
  double inducing_inverse_norm() const { return inducing_inverse_norm_; }

  /// k(w) = [σg² exp(−½‖(w − xτ)/ℓ‖²)]τ into `k` (size N), g's kernel. Does not allocate.
  template <typename Derived, typename OutDerived>
  void kernel_vector(const Eigen::MatrixBase<Derived>& w,
                     const Eigen::MatrixBase<OutDerived>& k) const {
    auto& out = const_cast<Eigen::MatrixBase<OutDerived>&>(k);
    for (Index t = 0; t < size_; ++t) out[t] = se_ard_kernel(hyper_, w, inputs_.row(t));
  }

  /// Posterior mean of z, m + s·k(w)ᵀβ. Does not allocate.
  template <typename Derived>
  typename Derived::Scalar mean(const Eigen::MatrixBase<Derived>& w) const {
    check_input(w);
    typename Derived::Scalar m(0);
    for (Index t = 0; t < size(); ++t) m += beta_[t] * se_ard_kernel(hyper_, w, inputs_.row(t));
    return scaled_mean(m);
  }

  /// Posterior mean of z and its gradient s·∂μg/∂w = −s·Λ⁻¹ Σ_τ βτ kτ(w) (w − xτ) into
  /// `gradient` (size D). Does not allocate.
  template <typename Derived, typename GradDerived>
  typename Derived::Scalar mean_and_gradient(const Eigen::MatrixBase<Derived>& w,
                                             const Eigen::MatrixBase<GradDerived>& gradient) const {
    check_input(w);
    using S = typename Derived::Scalar;
    auto& grad = const_cast<Eigen::MatrixBase<GradDerived>&>(gradient);
    grad.setZero();
    S m(0);
    for (Index t = 0; t < size(); ++t) {
      const S bk = beta_[t] * se_ard_kernel(hyper_, w, inputs_.row(t));
      m += bk;
      for (Index d = 0; d < input_dim(); ++d)
        grad[d] -= bk * (w[d] - inputs_(t, d)) / hyper_.lengthscales[d] / hyper_.lengthscales[d];
    }
    Scalar scale = scaling_.output_scale;  // a copy: see scaled_mean()
    for (Index d = 0; d < input_dim(); ++d) grad[d] *= scale;
    return scaled_mean(m);
  }

  /// Posterior variance of z, s²(σg² − k(w)ᵀK⁻¹k(w)) (+ s²σv² with Noise::include); the
  /// bracket is clamped at 0 against rounding before the noise is added. `work` is scratch of
  /// size N. Does not allocate.
  template <typename Derived, typename WorkDerived>
  typename Derived::Scalar variance(const Eigen::MatrixBase<Derived>& w, Noise noise,
                                    const Eigen::MatrixBase<WorkDerived>& work) const {
    check_input(w);
    using S = typename Derived::Scalar;
    auto& v = const_cast<Eigen::MatrixBase<WorkDerived>&>(work);
    kernel_vector(w, v);
    cholesky_lower().template triangularView<Eigen::Lower>().solveInPlace(v);
    S var = S(hyper_.signal_variance()) - v.squaredNorm();
    if (sparse_) var += inducing_correction(v);
    if (var < S(0)) var = S(0);
    if (noise == Noise::include) var += hyper_.noise_variance();
    Scalar scale = scaling_.output_scale;  // a copy: see scaled_mean()
    var *= scale;
    var *= scale;
    return var;
  }

  /// Convenience overload that allocates its scratch; not for real-time loops.
  template <typename Derived>
  typename Derived::Scalar variance(const Eigen::MatrixBase<Derived>& w,
                                    Noise noise = Noise::exclude) const {
    VectorX<typename Derived::Scalar> work(size());
    return variance(w, noise, work);
  }

  /// The same posterior with every stored quantity cast to NewScalar (no refactorisation).
  template <typename NewScalar>
  GpOutputTpl<NewScalar> cast() const {
    GpOutputTpl<NewScalar> out;
    out.hyper_ = hyper_.template cast<NewScalar>();
    out.scaling_ = scaling_.template cast<NewScalar>();
    out.inputs_ = inputs_.template cast<NewScalar>();
    out.targets_ = targets_.template cast<NewScalar>();
    out.chol_lower_ = chol_lower_.template cast<NewScalar>();
    out.beta_ = beta_.template cast<NewScalar>();
    out.gram_inverse_ = gram_inverse_.template cast<NewScalar>();
    out.inducing_cov_cholesky_ = inducing_cov_cholesky_.template cast<NewScalar>();
    out.inducing_factor_ = inducing_factor_.template cast<NewScalar>();
    out.inducing_inverse_norm_ = inducing_inverse_norm_;
    out.sparse_ = sparse_;
    out.size_ = size_;
    return out;
  }

 private:
  template <typename>
  friend class GpOutputTpl;
  template <typename>
  friend class GpModelTpl;
  // Hands over the factorisation it keeps up to date (gpmpc/gp/online.hpp).
  friend class OnlineGpOutput;

  // Rewrites this output as `source` (cast to Scalar) in place: no allocation when the
  // capacity holds source.size() points and the input dimensions agree (else the storage
  // grows).
  template <typename OtherScalar>
  void assign(const GpOutputTpl<OtherScalar>& source) {
    if (source.size() > capacity() || source.input_dim() != input_dim() || source.sparse_ ||
        sparse_) {
      *this = source.template cast<Scalar>();
      return;
    }
    overwrite(source.hyper_, source.scaling_, source.size(), source.inputs_, source.targets_,
              source.beta_, source.chol_lower_, source.gram_inverse_);
  }

  // Rewrites this output in place as the posterior of the first n rows of `inputs` (with their
  // targets, β, and the leading n × n blocks of L and K⁻¹), converted to Scalar. The capacity
  // must hold n and the input dimensions agree; does not allocate. Entries past the dictionary
  // are left as they were: the views never show them.
  template <typename S, typename Inputs, typename Vec, typename Mat>
  void overwrite(const SeArdHyperparametersTpl<S>& hyper, const OutputScalingTpl<S>& scaling,
                 Index n, const Inputs& inputs, const Vec& targets, const Vec& beta,
                 const Mat& chol_lower, const Mat& gram_inverse) {
    hyper_.signal_std = hyper.signal_std;
    hyper_.noise_std = hyper.noise_std;
    for (Index d = 0; d < input_dim(); ++d) hyper_.lengthscales[d] = hyper.lengthscales[d];
    scaling_.prior_mean = scaling.prior_mean;
    scaling_.output_scale = scaling.output_scale;
    size_ = n;
    for (Index t = 0; t < n; ++t) {
      for (Index d = 0; d < input_dim(); ++d) inputs_(t, d) = inputs(t, d);
      targets_[t] = targets[t];
      beta_[t] = beta[t];
    }
    for (Index c = 0; c < n; ++c)
      for (Index r = 0; r < n; ++r) {
        chol_lower_(r, c) = chol_lower(r, c);
        gram_inverse_(r, c) = gram_inverse(r, c);
      }
  }

  // m + s·μg and s²σ², in steps so that AD scalars with and without derivatives mix (see
  // sum_half in evaluator.hpp). The copies keep an AD product from resizing the stored
  // constants' (empty) derivative vectors.
  template <typename S>
  S scaled_mean(S g_mean) const {
    Scalar scale = scaling_.output_scale, mean = scaling_.prior_mean;
    g_mean *= scale;
    g_mean += mean;
    return g_mean;
  }
  Scalar scaled_variance(Scalar g_variance) const {
    Scalar scale = scaling_.output_scale;
    g_variance *= scale;
    g_variance *= scale;
    return g_variance;
  }
  template <typename Derived>
  void check_input(const Eigen::MatrixBase<Derived>& w) const {
    eigen_assert(w.size() == input_dim() && "GP input has the wrong dimension");
    (void)w;
  }

  void factorize() {
    const Index n = size();
    Matrix gram(n, n);
    for (Index i = 0; i < n; ++i) {
      for (Index j = 0; j < i; ++j)
        gram(i, j) = gram(j, i) = se_ard_kernel(hyper_, inputs_.row(i), inputs_.row(j));
      gram(i, i) = hyper_.signal_variance() + hyper_.noise_variance();
    }
    Eigen::LLT<Matrix> llt(gram);
    if (llt.info() != Eigen::Success)
      throw std::invalid_argument(
          "the Gram matrix K is not positive definite (repeated inputs with a tiny "
          "noise_std?); increase noise_std");
    chol_lower_ = llt.matrixL();
    beta_ = llt.solve(targets_);
    gram_inverse_ = llt.solve(Matrix::Identity(n, n));
    gram_inverse_ = (Scalar(0.5) * (gram_inverse_ + gram_inverse_.transpose())).eval();
    // A cast (AD) copy inherits the finiteness of the double model it was made from.
    if constexpr (std::is_floating_point_v<Scalar>)
      if (!chol_lower_.allFinite() || !beta_.allFinite() || !gram_inverse_.allFinite())
        throw std::invalid_argument(
            "the factorisation of the Gram matrix K is not finite (targets or variances too "
            "large?); rescale the data");
  }

  // A sparse output's factorisation: L of Kuu + jitter, β = Kuu⁻¹m, P = L⁻¹L_S (lower
  // triangular), R = Pᵀ and Q = Kuu⁻¹ − (L⁻ᵀP)(L⁻ᵀP)ᵀ, by triangular solves.
  void factorize_inducing() {
    const Index m = size();
    Matrix gram(m, m);
    for (Index i = 0; i < m; ++i) {
      for (Index j = 0; j < i; ++j)
        gram(i, j) = gram(j, i) = se_ard_kernel(hyper_, inputs_.row(i), inputs_.row(j));
      gram(i, i) = hyper_.signal_variance() * Scalar(1 + kInducingJitter);
    }
    Eigen::LLT<Matrix> llt(gram);
    if (llt.info() != Eigen::Success)
      throw std::invalid_argument(
          "Kuu of the inducing inputs is not positive definite even with its jitter; remove "
          "repeated inducing inputs");
    chol_lower_ = llt.matrixL();
    beta_ = llt.solve(targets_);
    Matrix p = chol_lower_.template triangularView<Eigen::Lower>().solve(inducing_cov_cholesky_);
    inducing_factor_ = p.transpose();
    Matrix g = chol_lower_.template triangularView<Eigen::Lower>().transpose().solve(p);
    gram_inverse_ = llt.solve(Matrix::Identity(m, m));
    inducing_inverse_norm_ = 0;
    for (Index c = 0; c < m; ++c) {
      double column = 0;
      for (Index r = 0; r < m; ++r) column += std::abs(value_of(gram_inverse_(r, c)));
      inducing_inverse_norm_ = std::max(inducing_inverse_norm_, column);
    }
    gram_inverse_ -= g * g.transpose();
    gram_inverse_ = (Scalar(0.5) * (gram_inverse_ + gram_inverse_.transpose())).eval();
    if constexpr (std::is_floating_point_v<Scalar>)
      if (!chol_lower_.allFinite() || !beta_.allFinite() || !gram_inverse_.allFinite() ||
          !inducing_factor_.allFinite())
        throw std::invalid_argument(
            "the factorisation of the inducing posterior is not finite (inducing mean or "
            "covariance too large?); rescale the data");
  }

  Hyperparameters hyper_;
  OutputScalingTpl<Scalar> scaling_;
  Index size_ = 0;       // N; the storage below holds capacity() ≥ N points
  RowMatrix inputs_;     // capacity × D, the dictionary in the first N rows
  Vector targets_;       // capacity
  Matrix chol_lower_;    // capacity × capacity, L in the leading N × N block
  Vector beta_;          // capacity
  Matrix gram_inverse_;  // capacity × capacity, K⁻¹ (or Q) in the leading N × N block
  // Sparse outputs only (else empty): L_S of the inducing posterior and R.
  Matrix inducing_cov_cholesky_;
  Matrix inducing_factor_;
  double inducing_inverse_norm_ = 0;
  bool sparse_ = false;
};

}  // namespace gpmpc
