/// \file
/// The squared-exponential kernel with automatic relevance determination, eq. (2)–(3).
#pragma once

#include <cmath>
#include <stdexcept>
#include <string>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/fwd.hpp"

namespace gpmpc {

/// Hyperparameters θ = (σg, ℓ, σv) of one scalar GP output, eq. (3):
/// κ(w, w') = σg² exp(−½ (w − w')ᵀ Λ⁻¹ (w − w')) + δ(w, w') σv², with Λ = diag(ℓ²).
template <typename Scalar>
struct SeArdHyperparametersTpl {
  Scalar signal_std{1};          ///< σg > 0: prior standard deviation of the latent function.
  VectorX<Scalar> lengthscales;  ///< ℓ ∈ R^D, every entry > 0, in the units of the input.
  Scalar noise_std{0};           ///< σv ≥ 0: standard deviation of the noise on the targets.

  Index input_dim() const { return lengthscales.size(); }             ///< D
  Scalar signal_variance() const { return signal_std * signal_std; }  ///< σg²
  Scalar noise_variance() const { return noise_std * noise_std; }     ///< σv²

  /// Throws std::invalid_argument naming the offending field when a value is not usable.
  /// `where` prefixes the message (e.g. "output 2").
  void validate(const std::string& where = "") const {
    const std::string prefix = where.empty() ? std::string() : where + ": ";
    using std::isfinite;
    if (!(isfinite(value_of(signal_std)) && value_of(signal_std) > 0))
      throw std::invalid_argument(prefix + "signal_std must be finite and > 0");
    if (!(isfinite(value_of(noise_std)) && value_of(noise_std) >= 0))
      throw std::invalid_argument(prefix + "noise_std must be finite and >= 0");
    if (!isfinite(value_of(signal_std) * value_of(signal_std)) ||
        !isfinite(value_of(noise_std) * value_of(noise_std)))
      throw std::invalid_argument(prefix +
                                  "signal_std or noise_std is so large that its "
                                  "square (the variance) overflows");
    if (lengthscales.size() == 0) throw std::invalid_argument(prefix + "lengthscales is empty");
    for (Index d = 0; d < lengthscales.size(); ++d)
      if (!(isfinite(value_of(lengthscales[d])) && value_of(lengthscales[d]) > 0))
        throw std::invalid_argument(prefix + "lengthscales[" + std::to_string(d) +
                                    "] must be finite and > 0");
  }

  /// The hyperparameters converted to NewScalar.
  template <typename NewScalar>
  SeArdHyperparametersTpl<NewScalar> cast() const {
    return {NewScalar(signal_std), lengthscales.template cast<NewScalar>(), NewScalar(noise_std)};
  }
};

/// Noise-free part of eq. (3): σg² exp(−½ Σ_d ((a_d − b_d)/ℓ_d)²). Does not allocate.
template <typename Scalar, typename DerivedA, typename DerivedB>
typename DerivedA::Scalar se_ard_kernel(const SeArdHyperparametersTpl<Scalar>& hyper,
                                        const Eigen::MatrixBase<DerivedA>& a,
                                        const Eigen::MatrixBase<DerivedB>& b) {
  using std::exp;
  using Result = typename DerivedA::Scalar;
  Result sq(0);
  for (Index d = 0; d < a.size(); ++d) {
    const Result r = (a[d] - b[d]) / hyper.lengthscales[d];
    sq += r * r;
  }
  return hyper.signal_variance() * exp(Result(-0.5) * sq);
}

}  // namespace gpmpc
