/// \file
/// Moments of z = g(w) at an uncertain input w ~ N(μw, Σw): the result type, the methods and
/// the status every evaluation returns (docs/method.md §3, eq. (9)–(10)).
#pragma once

#include "gpmpc/fwd.hpp"

namespace gpmpc {

/// How the moments of a GP at an uncertain input are approximated.
enum class MomentMethod {
  mean_equivalent,  ///< μz = μGP(μw), Σz = diag σ²GP(μw), Σwz = 0.
  taylor,           ///< First order, eq. (9): Σz = diag σ²GP(μw) + JΣwJᵀ, Σwz = ΣwJᵀ.
  exact             ///< Exact moment matching for the SE kernel, eq. (10a)–(10h).
};

/// Outcome of one moment evaluation. Anything but `success` leaves the result zeroed (never
/// NaN). The checks run in this order; the first that fails is reported.
enum class MomentStatus {
  success,                   ///< The result holds the moments.
  input_not_finite,          ///< μw or Σw holds NaN or Inf.
  covariance_not_symmetric,  ///< max|Σw − Σwᵀ| > 1e-9 · max|Σw| (entrywise).
  covariance_not_psd,  ///< Σw + 1e-9 · max(1, ‖Σw‖∞) · I is not positive definite (Σw
                       ///< has an eigenvalue below about −1e-9 · max(1, ‖Σw‖∞)), or it is
                       ///< so far from PSD at this model's lengthscales that Σw + Λi or
                       ///< Σw(Λi⁻¹ + Λj⁻¹) + I is not positive definite.
  numerical_failure,   ///< Finite, valid input whose moments overflowed (e.g. entries
                       ///< near 1e150 or beyond); the result is zeroed.
};

/// The enumerator's name, e.g. "covariance_not_psd" (as every status's to_string()).
inline const char* to_string(MomentStatus s) {
  switch (s) {
    case MomentStatus::success:
      return "success";
    case MomentStatus::input_not_finite:
      return "input_not_finite";
    case MomentStatus::covariance_not_symmetric:
      return "covariance_not_symmetric";
    case MomentStatus::covariance_not_psd:
      return "covariance_not_psd";
    case MomentStatus::numerical_failure:
      return "numerical_failure";
  }
  return "unknown";
}

/// Moments of z = g(w) ∈ R^nz at w ~ N(μw, Σw), w ∈ R^nw.
template <typename Scalar>
struct MomentsTpl {
  VectorX<Scalar> mean;       ///< μz = E[z], size nz.
  MatrixX<Scalar> cov;        ///< Σz = Cov(z), nz × nz, symmetric PSD, full (cross-output).
  MatrixX<Scalar> cross_cov;  ///< Σwz = Cov(w, z), nw × nz (rows: inputs, columns: outputs).
  /// G, nw × nz, with Σwz = Σw G: Jᵀ for Taylor, Σ_τ βτ qτ (Σw + Λ)⁻¹ ζτ per output for exact
  /// moments (and Jᵀ at Σw = 0, their limit), 0 for mean equivalence. For an input that is a
  /// linear image w = S·v of a Gaussian v, Cov(v, z) = Σv Sᵀ G: no inverse of a (typically
  /// singular) Σw is needed.
  MatrixX<Scalar> cross_gain;

  MomentsTpl() = default;
  MomentsTpl(Index nw, Index nz) { resize(nw, nz); }
  void resize(Index nw, Index nz) {
    mean.setZero(nz);
    cov.setZero(nz, nz);
    cross_cov.setZero(nw, nz);
    cross_gain.setZero(nw, nz);
  }
};

}  // namespace gpmpc
