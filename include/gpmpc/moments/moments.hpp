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

/// Outcome of one moment evaluation. Anything but `success` and `inaccurate` leaves the
/// result zeroed (never NaN). The checks run in this order; the first that fails is reported.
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
  /// The result holds the exact moments (finite, symmetric PSD), but the bound of their
  /// rounding beyond the point posterior's (docs/method.md §3: ε·cond(K)·σg²·Tr(ΣwΛ⁻¹) and
  /// the rounding of the constant of (10f)) exceeds kMomentAccuracyTolerance of a variance
  /// Σz,ii (MomentsTpl::variance_error_bound), or of √(Σz,ii Σz,jj) for Σz,ij:
  /// double precision does not resolve them for this model at this Σw (an ill-conditioned
  /// Gram matrix: dense data, long lengthscales, a small noise). Lower cond(K) — a noise
  /// floor, fewer points — or read them as such.
  inaccurate,
};

/// The fraction of Σz's scale that the rounding bound of the exact moments may reach before
/// the evaluation reports MomentStatus::inaccurate.
inline constexpr double kMomentAccuracyTolerance = 0.1;

/// Whether an evaluation that returned `s` holds moments: success, or inaccurate.
inline bool holds_moments(MomentStatus s) {
  return s == MomentStatus::success || s == MomentStatus::inaccurate;
}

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
    case MomentStatus::inaccurate:
      return "inaccurate";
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
  /// Exact moments: a bound of the rounding of Σz,ii beyond the point posterior's (docs/
  /// method.md §3), in the units of z, size nz; 0 for the other methods, whose variance is the
  /// point posterior's. MomentStatus::inaccurate says it exceeds kMomentAccuracyTolerance·Σz,ii.
  VectorXd variance_error_bound;

  MomentsTpl() = default;
  /// Zero moments of nz outputs on an nw-dimensional input.
  MomentsTpl(Index nw, Index nz) { resize(nw, nz); }
  /// Sizes every member for nz outputs on an nw-dimensional input, and zeroes it.
  void resize(Index nw, Index nz) {
    mean.setZero(nz);
    cov.setZero(nz, nz);
    cross_cov.setZero(nw, nz);
    cross_gain.setZero(nw, nz);
    variance_error_bound.setZero(nz);
  }
};

}  // namespace gpmpc
