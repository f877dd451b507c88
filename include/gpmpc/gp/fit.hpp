/// \file
/// From data to a GP model: train the hyperparameters, then pick the dictionary, then check
/// that the model is the prior far from the data (docs/fitting.md).
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "gpmpc/gp/dictionary.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/gp/sparse_training.hpp"
#include "gpmpc/gp/training.hpp"

namespace gpmpc {

/// What the fit of one output did.
struct OutputFitReport {
  SeArdHyperparameters hyperparameters;  ///< The trained (σg, ℓ, σv).
  double log_marginal_likelihood = 0;    ///< Eq. (4) on the rows of the training subset.
  int evaluations = 0;                   ///< Likelihood evaluations of the training.
  Index points_used = 0;                 ///< Distinct points that trained the hyperparameters.
  Index duplicates_merged = 0;           ///< Rows merged into an earlier row with the same inputs.
  Index dictionary_size = 0;             ///< Points the posterior conditions on.
  DictionaryStop dictionary_stop = DictionaryStop::all_points;  ///< Why it stopped growing.
  /// Root mean square, over every row, of the fitted mean minus the row's target.
  double rows_rmse = 0;
  /// The held-out subset: the reference's points outside the dictionary (the reference is the
  /// GP on every distinct point, or on DictionarySettings::reference_size of them).
  Index held_out = 0;
  Index reference_size = 0;  ///< Points the reference conditions on.
  /// Root mean square, over the held-out subset, of the fitted mean minus the reference's.
  double reference_gap = 0;
  /// Square root of the reference's mean latent variance over the held-out subset: how far
  /// the noise leaves the reference's own mean from the truth.
  double reference_std = 0;
  double signal_std_floor = 0;  ///< Lower bound of σg (TrainingSettings).
  double noise_std_floor = 0;   ///< Lower bound of σv (TrainingSettings).
  double far_variance = 0;      ///< Latent variance at the check's point far from the data.
  /// cond(K) of the dictionary's Gram matrix (GpOutput::gram_condition()), at most
  /// kMaxGramCondition (a fit beyond it is refused).
  double gram_condition = 1;
};

/// Whether the dictionary loses more than the noise explains: its mean is further from the
/// reference's (the GP on every point) than the reference's own standard deviation, so that
/// under the GP model its expected squared error is more than twice the reference's.
bool loses_accuracy(const OutputFitReport& report);

/// One line saying what the dictionary lost, why it stopped and what to change (for the stops
/// at max_size or time_budget: a sparse GP on inducing points, which uses every row), when
/// loses_accuracy() is true, or when a limit stopped the dictionary with a gap above the
/// default's accuracy condition (more than half the reference's standard deviation); else
/// empty.
std::string accuracy_warning(const OutputFitReport& report);

/// What fit_model() did, one entry per output.
struct FitReport {
  std::vector<OutputFitReport> outputs;  ///< One report per output, in the model's order.
};

/// Where fit_model() is, for FitSettings::progress.
struct FitProgress {
  /// An output's fit is about to start, or has finished (then `report` is set).
  enum class Stage { started, finished };
  /// Whether the output's fit starts or has finished.
  Stage stage = Stage::started;
  Index output = 0;   ///< 0-based index of the output.
  Index outputs = 0;  ///< Number of outputs being fitted.
  /// The output's report when finished (valid during the call only), else null.
  const OutputFitReport* report = nullptr;
};

/// A sparse GP in place of the dictionary (FitSettings::sparse).
struct SparseFitSettings {
  SparseApproximation approximation = SparseApproximation::vfe;  ///< VFE or FITC.
  Index inducing = 100;  ///< M, the inducing inputs of each output (see dictionary_sizes).
  bool optimize_inducing = false;  ///< Train the inducing inputs too (SparseTrainingSettings).
};

/// Settings of fit_model(): training settings, dictionary settings, applied to every output.
struct FitSettings {
  TrainingSettings training;      ///< Hyperparameter training of each output.
  DictionarySettings dictionary;  ///< Dictionary selection of each output.
  /// fit_model() only: output i's dictionary takes at most dictionary_sizes[i] points instead
  /// of dictionary.max_size (one entry per output; empty: max_size for every output). With
  /// dictionary.variance_threshold = 0 the sizes are exact (if the data has as many distinct
  /// points and the time budget is not spent). With `sparse`, output i has exactly
  /// dictionary_sizes[i] inducing inputs instead of sparse->inducing.
  std::vector<Index> dictionary_sizes;
  /// Set: each output is a sparse GP on inducing inputs, trained on every row
  /// (train_sparse_hyperparameters() with `training`'s bounds), and no dictionary is chosen
  /// (`dictionary` is unused); the report's dictionary_size is M and its dictionary_stop
  /// inducing_points. Unset (the default): a dictionary.
  std::optional<SparseFitSettings> sparse;
  /// Called by fit_model() as each output starts and finishes (setup time, never in a
  /// real-time path); empty: not called.
  std::function<void(const FitProgress&)> progress;
};

/// One output: hyperparameters by marginal likelihood (4) on the data with repeated input rows
/// merged, then a dictionary of the distinct points chosen by maximum posterior variance until
/// its mean is as accurate as the GP on every point (select_dictionary()); the
/// returned posterior conditions on the dictionary points only (a merged point carries the
/// mean of its rows' targets with the noise σv² of one row), and is checked by
/// check_prior_far_from_data(). If `report` is non-null it receives what the fit did.
/// \throws std::invalid_argument (or TrainingDataError) as train_hyperparameters() does, and
///         if the check fails.
GpOutput fit_output(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                    const Eigen::Ref<const VectorXd>& targets, const FitSettings& settings = {},
                    OutputFitReport* report = nullptr);

/// Every column of `targets` (N × nz) becomes one output, each with its own dictionary.
/// If `report` is non-null it receives one entry per output.
/// The inputs are checked once, before any output (check_training_inputs()).
/// \throws TrainingDataError naming the input column or the target column (the output) at
///         fault; std::invalid_argument for too few distinct points, bad settings, or
///         "output i: …" for other unusable data.
GpModel fit_model(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                  const Eigen::Ref<const MatrixXd>& targets, const FitSettings& settings = {},
                  FitReport* report = nullptr);

/// The check at the end of every fit: σg ≥ signal_std_floor, and at the point ten
/// lengthscales beyond the dictionary's largest value in every input the posterior is finite
/// with latent variance σg² to a relative 1e-6 (the prior's, not the collapse to zero of a
/// degenerate fit). \returns that variance.
/// \throws std::invalid_argument saying which part failed.
double check_prior_far_from_data(const GpOutput& output, double signal_std_floor);

}  // namespace gpmpc
