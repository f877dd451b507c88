/// \file
/// Hyperparameter training by maximising the log marginal likelihood, eq. (4).
#pragma once

#include <cstdint>

#include "gpmpc/gp/se_ard_kernel.hpp"

namespace gpmpc {

/// Log marginal likelihood (4) of targets y (N) at inputs X (N × D, one point per row):
/// log p(y | X, θ) = −½ yᵀK⁻¹y − ½ log det K − (N/2) log 2π.
/// If `gradient` is non-null it receives ∂/∂ log θ in the order
/// (log σg, log ℓ1 … log ℓD, log σv), size D + 2.
/// \throws std::invalid_argument on size mismatch or invalid hyperparameters;
///         std::runtime_error if K is not positive definite.
double log_marginal_likelihood(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                               const Eigen::Ref<const VectorXd>& targets,
                               const SeArdHyperparameters& hyper, VectorXd* gradient = nullptr);

/// Options of train_hyperparameters(). The defaults suit standardised data of a few thousand
/// points; the noise floor keeps K = K_se + σv²I safely positive definite.
struct TrainingOptions {
  int max_iterations = 200;          ///< L-BFGS-B iterations per start.
  int restarts = 0;                  ///< Extra random starts around the default start.
  std::uint64_t seed = 1;            ///< Seed for the restarts and the data subset.
  Index max_points = 2000;           ///< Subset of data: at most this many points (random, seeded).
  double min_noise_ratio = 1e-3;     ///< Floor σv ≥ min_noise_ratio · std(y).
  double gradient_tolerance = 1e-5;  ///< Stop when ‖projected ∇ log p‖∞ ≤ tol · N.
};

/// What train_hyperparameters() found.
struct TrainingResult {
  SeArdHyperparameters hyperparameters;
  double log_marginal_likelihood = 0;  ///< On the training subset.
  int evaluations = 0;                 ///< Likelihood evaluations, summed over all starts.
  Index points_used = 0;               ///< Size of the training subset.
};

/// Maximises (4) over log-hyperparameters with its analytic gradient (L-BFGS-B from LBFGSpp),
/// starting from a data-driven default (σg = std(y), ℓd = std(X[:,d]), σv = 0.1·std(y)) and
/// optionally from `restarts` perturbed starts; the best start wins.
/// \throws std::invalid_argument on empty or non-finite data or size mismatch.
TrainingResult train_hyperparameters(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                     const Eigen::Ref<const VectorXd>& targets,
                                     const TrainingOptions& options = {});

}  // namespace gpmpc
