/// \file
/// Sparse (inducing-point) GP training for one scalar output on every row: L-BFGS-B on the VFE
/// bound or the FITC likelihood of sparse_gp.hpp, over the hyperparameters and optionally the
/// inducing inputs, from k-means or greedy-dictionary inducing inputs.
#pragma once

#include <cstdint>

#include "gpmpc/gp/sparse_gp.hpp"
#include "gpmpc/gp/training.hpp"

namespace gpmpc {

/// How train_sparse_hyperparameters() chooses the initial inducing inputs.
enum class InducingInit {
  /// k-means of the inputs, each column divided by its spread: k-means++ seeding (seeded by
  /// TrainingSettings::seed), then kmeans_iterations Lloyd steps. The centres follow the
  /// density of the data.
  kmeans,
  /// The greedy maximum-variance dictionary of select_dictionary() on the distinct inputs at
  /// the start hyperparameters, taking exactly M points: rows of the data, spread out
  /// evenly over the inputs' range.
  greedy_dictionary,
};

/// "kmeans" or "greedy_dictionary".
const char* to_string(InducingInit init);

/// Settings of train_sparse_hyperparameters().
struct SparseTrainingSettings {
  /// The bounds and the optimiser's settings, as for train_hyperparameters(): noise and signal
  /// floors, the lengthscale box, max_iterations, gradient_tolerance, restarts, seed and
  /// min_points. max_points does not apply: the sparse model trains on every row.
  TrainingSettings training;
  Index inducing = 100;  ///< M, the number of inducing inputs; 1 ≤ M ≤ distinct input rows.
  SparseApproximation approximation = SparseApproximation::vfe;  ///< The objective.
  /// Also move the inducing inputs (M·D more parameters, each kept inside the inputs'
  /// bounding box) rather than only the hyperparameters.
  bool optimize_inducing = false;
  /// How the inducing inputs start. k-means is the default: on the 4-D benchmark of
  /// docs/fitting.md (benchmarks/sparse_fit.cpp, VFE, 20 000 rows) its held-out RMSE at M =
  /// 50, 100, 200 is 0.083, 0.030, 0.0245 against the greedy dictionary's 0.094, 0.041,
  /// 0.0243: lower at 50 and 100, the same to 1 % at 200.
  InducingInit init = InducingInit::kmeans;
  int kmeans_iterations = 10;  ///< Lloyd iterations of InducingInit::kmeans; ≥ 0.
};

/// What train_sparse_hyperparameters() found.
struct SparseTrainingResult {
  SeArdHyperparameters hyperparameters;  ///< The maximiser found.
  RowMatrixX<double> inducing;           ///< U, M × D: the initial inputs, or the optimised.
  double log_likelihood = 0;  ///< The objective (VFE bound or FITC likelihood) at the result.
  /// The objective at the start of the first start (NaN if Kuu + jitter did not factorise
  /// there).
  double initial_log_likelihood = 0;
  int evaluations = 0;          ///< Objective evaluations, summed over all starts.
  double signal_std_floor = 0;  ///< The lower bound σg had.
  double noise_std_floor = 0;   ///< The lower bound σv had.
  SparsePosterior posterior;    ///< The posterior at the result.
};

/// Maximises the VFE bound or the FITC likelihood (sparse_log_likelihood()) on all rows over
/// the log-hyperparameters, and the inducing inputs if optimize_inducing, with L-BFGS-B from
/// LBFGSpp, from the data-driven start and in the box of train_hyperparameters() (relative to
/// the targets' scale and the inputs' spreads). Repeated rows need no merging: no Gram matrix
/// of the inputs is factorised. O(N M²) per evaluation.
/// \throws std::invalid_argument on the data and settings train_hyperparameters() refuses
///         (TrainingDataError on a constant or out-of-range column), on M < 1, M > N, M above
///         the number of distinct inputs, and on kmeans_iterations < 0.
SparseTrainingResult train_sparse_hyperparameters(
    const Eigen::Ref<const RowMatrixX<double>>& inputs, const Eigen::Ref<const VectorXd>& targets,
    const SparseTrainingSettings& settings = {});

}  // namespace gpmpc
