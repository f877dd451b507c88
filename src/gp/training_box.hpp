// What the full-GP training (training.cpp) and the sparse training (sparse_training.cpp) share:
// the checks of the data and the settings, the scale of the targets, and the data-driven start
// and box of the log-hyperparameters (docs/fitting.md). Private to the library.
#pragma once

#include "gpmpc/gp/training.hpp"

namespace gpmpc::detail {

/// Refuses sizes that disagree, empty data and non-finite values.
void check_data(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                const Eigen::Ref<const VectorXd>& targets);

/// Refuses settings outside their documented ranges.
void check_settings(const TrainingSettings& settings);

/// Refuses too few distinct points and inputs that are constant or out of range; returns the
/// spread of every input over the distinct points.
VectorXd checked_input_spreads(const MergedData& data, const TrainingSettings& settings);

/// Sample standard deviation (0 for fewer than two values).
double standard_deviation(const Eigen::Ref<const VectorXd>& v);

/// The scale s of the targets (docs/fitting.md): `row_spread`, their spread over the rows
/// trained on (over all rows if that is degenerate), their root mean square if they are
/// constant, raised to min_signal_std. Refuses a scale that is zero or out of range.
double target_scale(const Eigen::Ref<const VectorXd>& targets, double row_spread,
                    const TrainingSettings& settings);

/// Log-hyperparameters θ = (log σg, log ℓ1..ℓD, log σv) ↔ hyperparameters.
SeArdHyperparameters from_log(const VectorXd& theta);
VectorXd to_log(const SeArdHyperparameters& hyper);  ///< See from_log().

/// The box of the log-hyperparameters and the start inside it.
struct LogBox {
  VectorXd start, lower, upper;
  double signal_floor = 0, noise_floor = 0;
};

/// σg ∈ [max(min_signal_std, min_signal_ratio·s), 1e3·s], σv ∈ [min_noise_ratio·s, 10·s],
/// ℓd in the ratios of TrainingSettings times input_spreads[d]; the start σg = s, ℓ =
/// input_spreads, σv = 0.1·s, clamped into the box.
LogBox log_box(const Eigen::Ref<const VectorXd>& input_spreads, double scale,
               const TrainingSettings& settings);

}  // namespace gpmpc::detail
