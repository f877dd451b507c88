/// \file
/// Sparse (inducing-point) GPs of one scalar output: the collapsed variational bound of Titsias
/// (2009, "VFE") and the FITC likelihood of Snelson & Ghahramani (2006) with their analytic
/// gradients, and the posterior they define (as a SparsePosterior and as a sparse GpOutput).
/// Their training is in sparse_training.hpp.
///
/// With N rows X, M ≪ N inducing inputs U (one per row), Kuu = κ(U, U) + jitter, Kuf = κ(U, X)
/// and Qff = Kfu Kuu⁻¹ Kuf (the Nyström approximation of Kff), both models are Gaussian with
/// covariance Qff + Λ, Λ = diag(λ):
///  - VFE: λᵢ = σv², and the bound subtracts tr(Kff − Qff)/(2σv²);
///  - FITC: λᵢ = κ(xᵢ, xᵢ) − Qff,ᵢᵢ + σv².
///
/// Everything is computed through L (Kuu + jitter = LLᵀ), V = L⁻¹Kuf and the Woodbury form
/// B = I + V Λ⁻¹ Vᵀ = L_B L_Bᵀ, whose eigenvalues are at least 1: no explicit inverse, no
/// N × N matrix, O(N M²) time. The rows are processed in blocks, so memory is O(M² + block·M)
/// besides the data.
#pragma once

#include <string>

#include "gpmpc/gp/gp_output.hpp"
#include "gpmpc/gp/se_ard_kernel.hpp"

namespace gpmpc {

/// Which inducing-point approximation of the GP.
enum class SparseApproximation {
  vfe,   ///< Titsias' variational free energy: the collapsed evidence lower bound.
  fitc,  ///< Fully independent training conditional: exact prior variance at every row.
};

/// "vfe" or "fitc".
const char* to_string(SparseApproximation approximation);

/// The approximation named "vfe" or "fitc".
/// \throws std::invalid_argument naming the unknown name and the known ones.
SparseApproximation parse_sparse_approximation(const std::string& name);

/// The sparse model's objective on all N rows: for `approximation` VFE the collapsed bound
/// log N(y | 0, Qff + σv²I) − tr(Kff − Qff)/(2σv²) (Titsias 2009), for FITC the log
/// likelihood log N(y | 0, Qff + diag(Kff − Qff) + σv²I) (Snelson & Ghahramani 2006).
/// Kuu carries the jitter of kInducingJitter.
/// \param inputs     N × D, one row per point.
/// \param targets    N.
/// \param inducing   M × D inducing inputs U, one per row (M ≥ 1).
/// \param hyper      hyperparameters; noise_std must be > 0 (Λ is inverted).
/// \param approximation VFE or FITC.
/// \param hyper_gradient if non-null, receives ∂/∂ log θ in the order of
///        log_marginal_likelihood(): (log σg, log ℓ1 … log ℓD, log σv), size D + 2.
/// \param inducing_gradient if non-null, receives ∂/∂U, M × D.
/// O(N M² + N M D) time with either gradient or both.
/// \throws std::invalid_argument on sizes that disagree, empty or non-finite data, invalid
///         hyperparameters or noise_std = 0; std::runtime_error if Kuu + jitter is not
///         positive definite to rounding.
double sparse_log_likelihood(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                             const Eigen::Ref<const VectorXd>& targets,
                             const Eigen::Ref<const RowMatrixX<double>>& inducing,
                             const SeArdHyperparameters& hyper, SparseApproximation approximation,
                             VectorXd* hyper_gradient = nullptr,
                             RowMatrixX<double>* inducing_gradient = nullptr);

/// The posterior of the latent function g given all N rows through M inducing inputs, with
/// Λ = σv²I (VFE) or diag(Kff − Qff) + σv²I (FITC), Kuu including the jitter, and
/// Σ = (Kuu + Kuf Λ⁻¹ Kfu)⁻¹ = L_uu⁻ᵀ B⁻¹ L_uu⁻¹ the posterior precision's inverse:
/// μ(w) = k(w)ᵀβ and σ²(w) = κ(w, w) − k(w)ᵀ(Kuu⁻¹ − Σ)k(w), k(w) = κ(U, w) (size M).
/// It has the form of a GpOutput's (5), with β and variance_weight in place of K⁻¹Z and K⁻¹.
struct SparsePosterior {
  SeArdHyperparameters hyperparameters;  ///< The kernel's σg, ℓ and the noise σv.
  SparseApproximation approximation = SparseApproximation::vfe;  ///< The Λ above.
  RowMatrixX<double> inducing;  ///< U, M × D, one inducing input per row.
  /// β = Σ Kuf Λ⁻¹ y = L_uu⁻ᵀ B⁻¹ L_uu⁻¹ Kuf Λ⁻¹ y (M): the mean is μ(w) = k(w)ᵀβ.
  VectorXd beta;
  /// L_uu, lower triangular M × M (zero above the diagonal): Kuu + jitter = L_uu L_uuᵀ.
  MatrixXd chol_inducing;
  /// L_B, lower triangular M × M (zero above the diagonal): B = I + L_uu⁻¹ Kuf Λ⁻¹ Kfu L_uu⁻ᵀ
  /// = L_B L_Bᵀ, so σ²(w) = κ(w, w) − ‖L_uu⁻¹k‖² + ‖L_B⁻¹ L_uu⁻¹ k‖².
  MatrixXd chol_b;
  /// Q = Kuu⁻¹ − Σ = L_uu⁻ᵀ (I − B⁻¹) L_uu⁻¹ (M × M, symmetric, positive semidefinite), formed
  /// by triangular solves: σ²(w) = κ(w, w) − k(w)ᵀ Q k(w).
  MatrixXd variance_weight;

  Index size() const { return inducing.rows(); }  ///< M.

  /// μ(w) = k(w)ᵀβ at one input w (size D). Allocates; for reports and tests.
  double predict_mean(const Eigen::Ref<const VectorXd>& w) const;
  /// σ²(w) = κ(w, w) − ‖L_uu⁻¹k‖² + ‖L_B⁻¹L_uu⁻¹k‖², clamped at 0 against rounding, plus σv²
  /// with Noise::include. Allocates; for reports and tests.
  double predict_variance(const Eigen::Ref<const VectorXd>& w, Noise noise = Noise::exclude) const;
};

/// The posterior u ~ N(m, S) of the values at the inducing inputs that `posterior` implies,
/// the form of a sparse GpOutput and of the model file: m = (Kuu + jitter)β and
/// S = L_uu B⁻¹ L_uuᵀ, whose factor L_S comes from a QR factorisation of L_B⁻¹L_uuᵀ (S is never
/// formed). O(M³).
InducingPosterior inducing_posterior(const SparsePosterior& posterior);

/// The sparse GpOutput of `posterior`, with the output scaling `scaling`.
/// \throws std::invalid_argument as the sparse GpOutput constructor.
GpOutput to_gp_output(const SparsePosterior& posterior, const OutputScaling& scaling = {});

/// The posterior of the sparse model (SparsePosterior) on all N rows. O(N M² + M³).
/// \throws as sparse_log_likelihood().
SparsePosterior sparse_posterior(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                 const Eigen::Ref<const VectorXd>& targets,
                                 const Eigen::Ref<const RowMatrixX<double>>& inducing,
                                 const SeArdHyperparameters& hyper,
                                 SparseApproximation approximation);

}  // namespace gpmpc
