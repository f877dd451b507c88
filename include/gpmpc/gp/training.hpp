/// \file
/// Hyperparameter training by maximising the log marginal likelihood, eq. (4), with a defined
/// behaviour on degenerate data (docs/fitting.md): a refusal naming the cause and the column,
/// or a documented floor.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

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

/// Spreads (sample standard deviations) outside [kSmallestSpread, kLargestSpread] are refused:
/// inside, the squares of the spreads, of the lengthscale and σg bounds and of the noise floor
/// are normal doubles with a wide margin, so the kernel and the moments neither overflow nor
/// underflow.
inline constexpr double kSmallestSpread = 1e-100;
inline constexpr double kLargestSpread = 1e100;  ///< See kSmallestSpread.
/// A column whose spread is at most kConstantTolerance · max |value| is constant: its variation
/// is rounding, not data.
inline constexpr double kConstantTolerance = 1e-12;

/// Settings of train_hyperparameters(). The defaults suit standardised data of a few thousand
/// points. The scale of a target, s, is its sample standard deviation (its root mean square if
/// it is constant), raised to min_signal_std; every bound below is relative to s or to the
/// spread of an input, so the fit does not depend on the data's units.
struct TrainingSettings {
  int max_iterations = 200;  ///< L-BFGS-B iterations per start.
  int restarts = 0;          ///< Extra random starts around the default start.
  std::uint64_t seed = 1;    ///< Seed for the restarts and the data subset.
  Index max_points = 2000;   ///< Subset of data: at most this many distinct points.
  /// Floor σv ≥ min_noise_ratio · s: keeps K = K_se + σv²I well conditioned; in (0, 10).
  double min_noise_ratio = 1e-3;
  double gradient_tolerance = 1e-5;  ///< Stop when ‖projected ∇ log p‖∞ ≤ tol · N.
  /// Refuse data with fewer distinct input points (after merging repeated rows); ≥ 2.
  Index min_points = 2;
  /// Floor σg ≥ min_signal_ratio · s, in (0, 1]: the prior variance σg², which the model
  /// predicts far from the data, never collapses.
  double min_signal_ratio = 1e-3;
  /// Absolute floor σg ≥ min_signal_std (0: none). A target that is zero in every row has no
  /// scale of its own: it is refused unless this is > 0, which then sets its scale.
  double min_signal_std = 0;
  /// Lengthscale box ℓd ∈ [min_lengthscale_ratio, max_lengthscale_ratio] · spread of input d.
  double min_lengthscale_ratio = 1e-3;
  double max_lengthscale_ratio = 1e3;  ///< See min_lengthscale_ratio.
};

/// What train_hyperparameters() found.
struct TrainingResult {
  /// The maximiser found.
  SeArdHyperparameters hyperparameters;
  double log_marginal_likelihood = 0;  ///< On the rows of the training subset.
  int evaluations = 0;                 ///< Likelihood evaluations, summed over all starts.
  Index points_used = 0;               ///< Distinct points in the training subset.
  Index duplicates_merged = 0;         ///< Rows merged into an earlier row with equal inputs.
  double signal_std_floor = 0;         ///< The lower bound σg had.
  double noise_std_floor = 0;          ///< The lower bound σv had.
};

/// Training data that cannot give a usable model, for a reason tied to one column: an input
/// (a column of the inputs) or a target (a column of fit_model's targets; 0 for a vector).
/// `what()` reads "input column 1 <cause>" or "target column 0 <cause>", the cause being the
/// rest of a sentence ("is constant …").
class TrainingDataError : public std::invalid_argument {
 public:
  /// Which kind of column the error is about.
  enum class Role { input, target };
  /// The error about column `column` (0-based) of the inputs or targets; `cause` is the rest of
  /// the sentence.
  TrainingDataError(Role role, Index column, const std::string& cause)
      : std::invalid_argument(std::string(role == Role::input ? "input" : "target") + " column " +
                              std::to_string(column) + " " + cause),
        role_(role),
        column_(column),
        cause_(cause) {}
  Role role() const { return role_; }                  ///< Input or target.
  Index column() const { return column_; }             ///< 0-based index of the column.
  const std::string& cause() const { return cause_; }  ///< The message without the column.

 private:
  Role role_;
  Index column_;
  std::string cause_;
};

/// Training data with exactly repeated input rows merged: m distinct points, each with the
/// mean of its rows' targets. Repeated rows at one point are one observation of the mean with
/// noise σv²/count plus a scatter that depends on σv alone, so the likelihood of the merged
/// data equals that of the rows (train_hyperparameters() uses it that way).
struct MergedData {
  RowMatrixX<double> inputs;  ///< m × D distinct inputs, in the order of their first row.
  VectorXd targets;           ///< m mean targets.
  VectorXd counts;            ///< m: how many rows each point stands for (≥ 1).
  VectorXd scatter;           ///< m: Σ (y − mean)² over each point's rows.
  Index rows = 0;             ///< N, the rows merged.
  Index duplicates() const { return rows - inputs.rows(); }  ///< N − m.
};

/// Merges rows of `inputs` (N × D) that are exactly equal. O(N log N · D).
/// \throws std::invalid_argument on size mismatch.
MergedData merge_duplicate_inputs(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                  const Eigen::Ref<const VectorXd>& targets);

/// The checks train_hyperparameters() makes of its settings and inputs alone (the same for
/// every output of a model): finite, non-empty, at least min_points distinct rows, and no
/// input column constant or with a spread outside [kSmallestSpread, kLargestSpread].
/// \throws std::invalid_argument, or TrainingDataError naming the input column.
void check_training_inputs(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                           const TrainingSettings& settings = {});

/// Maximises (4) over log-hyperparameters with its analytic gradient (L-BFGS-B from LBFGSpp),
/// on the data with repeated input rows merged, starting from a data-driven default
/// (σg = s, ℓd = spread of input d, σv = 0.1·s) and optionally from `restarts` perturbed
/// starts; the best start wins. σg, σv and ℓ stay in the boxes of TrainingSettings.
/// \throws std::invalid_argument on empty or non-finite data, size mismatch, bad settings, or
///         fewer than min_points distinct inputs; TrainingDataError (an invalid_argument) on an
///         input that is constant or whose spread is outside [kSmallestSpread, kLargestSpread],
///         and on a target whose scale is zero or outside that range.
TrainingResult train_hyperparameters(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                     const Eigen::Ref<const VectorXd>& targets,
                                     const TrainingSettings& settings = {});

}  // namespace gpmpc
