/// \file
/// One scalar GP output: SE-ARD kernel, zero prior mean, its own dictionary, eq. (5).
#pragma once

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>

#include "gpmpc/gp/se_ard_kernel.hpp"

namespace gpmpc {

/// A scalar Gaussian-process posterior, eq. (5): μ(w) = k(w)ᵀβ, β = K⁻¹Z,
/// σ²(w) = κ(w,w) − k(w)ᵀK⁻¹k(w), with K = [κ(xτ, xτ')] including σv² on its diagonal.
///
/// The dictionary (the points xτ, one per row of `inputs()`) is fixed at construction; the
/// Cholesky factor of K, β and K⁻¹ are computed once there. Evaluation never allocates and is
/// templated on the input's scalar so automatic differentiation passes through it; `cast()`
/// gives the same posterior in another scalar type (the data become constants).
/// A GP with an empty dictionary is the prior: μ = 0, σ² = σg² (+ σv²).
template <typename Scalar>
class GpOutputTpl {
 public:
  using Vector = VectorX<Scalar>;
  using Matrix = MatrixX<Scalar>;
  using RowMatrix = RowMatrixX<Scalar>;
  using Hyperparameters = SeArdHyperparametersTpl<Scalar>;

  GpOutputTpl() = default;

  /// \param hyper   hyperparameters; validated.
  /// \param inputs  N × D dictionary inputs, one point per row (N may be 0).
  /// \param targets N targets Zτ.
  /// \throws std::invalid_argument on sizes that disagree, non-finite data, or a Gram matrix
  ///         that is not positive definite (a noise_std of zero on repeated points).
  GpOutputTpl(Hyperparameters hyper, RowMatrix inputs, Vector targets)
      : hyper_(std::move(hyper)), inputs_(std::move(inputs)), targets_(std::move(targets)) {
    hyper_.validate();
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
    factorize();
  }

  Index size() const { return inputs_.rows(); }           ///< N, the dictionary size.
  Index input_dim() const { return hyper_.input_dim(); }  ///< D.
  const Hyperparameters& hyperparameters() const { return hyper_; }
  const RowMatrix& inputs() const { return inputs_; }           ///< N × D dictionary points.
  const Vector& targets() const { return targets_; }            ///< N targets.
  const Vector& beta() const { return beta_; }                  ///< β = K⁻¹Z.
  const Matrix& cholesky_lower() const { return chol_lower_; }  ///< L with K = LLᵀ.
  const Matrix& gram_inverse() const { return gram_inverse_; }  ///< K⁻¹ (used by (10b)).

  /// k(w) = [σg² exp(−½‖(w − xτ)/ℓ‖²)]τ into `k` (size N). Does not allocate.
  template <typename Derived, typename OutDerived>
  void kernel_vector(const Eigen::MatrixBase<Derived>& w,
                     const Eigen::MatrixBase<OutDerived>& k) const {
    auto& out = const_cast<Eigen::MatrixBase<OutDerived>&>(k);
    for (Index t = 0; t < size(); ++t) out[t] = se_ard_kernel(hyper_, w, inputs_.row(t));
  }

  /// Posterior mean μ(w) = k(w)ᵀβ. Does not allocate.
  template <typename Derived>
  typename Derived::Scalar mean(const Eigen::MatrixBase<Derived>& w) const {
    check_input(w);
    typename Derived::Scalar m(0);
    for (Index t = 0; t < size(); ++t) m += beta_[t] * se_ard_kernel(hyper_, w, inputs_.row(t));
    return m;
  }

  /// Posterior mean and its gradient ∂μ/∂w = −Λ⁻¹ Σ_τ βτ kτ(w) (w − xτ) into `gradient`
  /// (size D). Does not allocate.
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
    return m;
  }

  /// Posterior variance σ²(w) = σg² − k(w)ᵀK⁻¹k(w) (+ σv² with Noise::include), clamped at 0
  /// against rounding. `work` is scratch of size N. Does not allocate.
  template <typename Derived, typename WorkDerived>
  typename Derived::Scalar variance(const Eigen::MatrixBase<Derived>& w, Noise noise,
                                    const Eigen::MatrixBase<WorkDerived>& work) const {
    check_input(w);
    using S = typename Derived::Scalar;
    auto& v = const_cast<Eigen::MatrixBase<WorkDerived>&>(work);
    kernel_vector(w, v);
    chol_lower_.template triangularView<Eigen::Lower>().solveInPlace(v);
    S var = S(hyper_.signal_variance()) - v.squaredNorm();
    if (var < S(0)) var = S(0);
    if (noise == Noise::include) var += hyper_.noise_variance();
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
    out.inputs_ = inputs_.template cast<NewScalar>();
    out.targets_ = targets_.template cast<NewScalar>();
    out.chol_lower_ = chol_lower_.template cast<NewScalar>();
    out.beta_ = beta_.template cast<NewScalar>();
    out.gram_inverse_ = gram_inverse_.template cast<NewScalar>();
    return out;
  }

 private:
  template <typename>
  friend class GpOutputTpl;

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

  Hyperparameters hyper_;
  RowMatrix inputs_;
  Vector targets_;
  Matrix chol_lower_;
  Vector beta_;
  Matrix gram_inverse_;
};

}  // namespace gpmpc
