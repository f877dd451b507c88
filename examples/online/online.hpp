/// \file
/// Learning in the loop on the Van der Pol example (examples/vanderpol/, the paper's §5.2):
/// the same plant, reference and LPV-EM controller, run twice over several periods of the
/// reference in the same program:
///
///   "LPV-EM"         the friction GP trained offline on the example's 30 noisy samples;
///   "LPV-EM-online"  a GP fitted on the first 3 of those samples only, which then learns the
///                    friction from the loop's own measured transitions (TransitionLearner,
///                    docs/online.md).
///
/// At step k the online controller first offers the transition x(k−1), u(k−1) → x(k) to the
/// learner, which writes what it admits into the model the LPV-EM controller propagates, and
/// then runs the LPV-EM step on the updated model. Its time per input is the sum of both.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "common/report.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/gp/online.hpp"
#include "gpmpc/model/transition_learner.hpp"
#include "vanderpol/vanderpol.hpp"

namespace gpmpc::examples::online {

/// The period of the Van der Pol example's reference (vanderpol::reference_at).
inline constexpr double kReferencePeriod = 7.0;

/// The names of the two rows, in the order they are run and reported.
inline const char* const kOfflineName = "LPV-EM";
inline const char* const kOnlineName = "LPV-EM-online";

/// The budget and admission thresholds of the online GP: 40 points, the library's default
/// thresholds (variance 0.01, error 2, outlier 6). The budget sets the controller's cost, since
/// the exact moments of every stage sum over the dictionary (O(m²) per stage once m ≳ 30): at
/// m = 40 an LPV-EM step with its update stays near the offline row's (m = 30), ≈ 0.5 ms, and
/// the points still cover the velocities the reference visits (|v| ≤ 2.3) at about two per
/// lengthscale. With σv = 0.6 the latent variance along the path stays above 1 % of the
/// prior's, so nearly every sample is admitted and the least useful point leaves: the
/// dictionary follows the loop. The outlier threshold rejects none of the loop's samples
/// (their error against the start GP is within 6 predictive standard deviations).
BudgetSettings default_budget();

/// Everything the example fixes.
struct Settings {
  /// The Van der Pol example's settings (Ts, Np, weights, Algorithm 1, its 30-sample data
  /// set for the offline row); `steps` is ignored, the run lasts `periods` periods.
  vanderpol::Settings vanderpol;
  Index periods = 4;  ///< periods of the reference the loop runs (7 s each)
  /// The online GP starts from the first `start_points` samples of the offline row's data set
  /// (start_data()).
  Index start_points = 3;
  /// Floor of the start fit's noise σv (fit_start_model()): the samples' noise, √0.36.
  double start_noise_std = 0.6;
  BudgetSettings budget = default_budget();
  /// The learner's re-training of the hyperparameters in the background (off by default:
  /// period 0); `--retrain-period` turns it on.
  RetrainingSettings retraining;
};

/// Steps of one reference period, T / Ts (350 at Ts = 0.02 s).
/// \throws std::invalid_argument if T is not a whole number of sampling periods.
Index steps_per_period(const Settings& settings);
/// periods · steps_per_period().
Index total_steps(const Settings& settings);

/// The online GP's start: the first start_points samples of the Van der Pol example's data
/// set (vanderpol::make_training_data(training_points, noise_variance, seed), the offline
/// row's 30 samples), which lie in its cluster near rest (|v| ≲ 0.3).
/// \throws std::invalid_argument unless 2 ≤ start_points ≤ training_points.
vanderpol::TrainingData start_data(const Settings& settings);

/// The online GP before the loop: vanderpol::fit_friction_model()'s fit (marginal likelihood
/// with 4 restarts, every point kept), with σv ≥ start_noise_std. Three samples cannot tell
/// noise from signal: unbounded, the likelihood interpolates them (σv → its floor, 1e-3 of
/// the targets' spread), and the confidently wrong model then rejects the loop's correct
/// measurements as outliers. The floor is the noise the samples are known to have.
GpModel fit_start_model(const vanderpol::TrainingData& data, const Settings& settings);

/// The tracking error e(k) = ‖r(k) − C x(k)‖∞ over the first and over the last period: its
/// maximum and its root mean square.
struct PeriodErrors {
  double first = 0, last = 0;          ///< max e(k)
  double first_rms = 0, last_rms = 0;  ///< sqrt(mean e(k)²)
};
/// \param output_matrix C (ny × nx); empty means C = I.
/// \throws std::invalid_argument if C does not match the log, or unless
///         1 ≤ steps_per_period ≤ N.
PeriodErrors period_errors(const ClosedLoopLog& log, const MatrixXd& output_matrix,
                           Index steps_per_period);

/// max |μ(v) − gd(v)| of a friction GP against the true friction over v ∈ [v_min, v_max]
/// (a grid of step 0.01 with both ends), e.g. the velocities a run visited.
/// \throws std::invalid_argument unless v_min ≤ v_max, both finite.
double friction_error_max(const GpOutput& gp, double v_min, double v_max);

/// The offline row: the Van der Pol example's LPV-EM on its 30-sample GP, over the run.
/// `offline_time_s` is the data and fit time; `extra` holds both period errors (max and rms)
/// and the GP's friction_error_max() over the velocities of the run.
ControllerRun run_offline(const Settings& settings, const ProgressCallback& progress = {});

/// The online GP as the controller used it at one step (after that step's update).
struct Snapshot {
  Index step = 0;
  GpOutput gp;
};

/// Called at every step right after the learner's update, outside the timed part, with the
/// step and the learner: the fault tests offer it extra (faulty) transitions there.
using LearnerHook = std::function<void(Index k, TransitionLearner& learner)>;

/// The online row and what the learner did at every step.
struct OnlineRun {
  ControllerRun run;              ///< the row: period errors and the learner's figures in `extra`
  vanderpol::TrainingData start;  ///< the samples the GP started from
  /// Per step k: the update's time (0 at k = 0, where there is no transition yet), the
  /// dictionary size after it, the status of its sample (admitted at k = 0 by convention,
  /// see `learned`), and the learner's counters after it.
  std::vector<double> update_time_s;
  std::vector<Index> dictionary_size;
  std::vector<SampleStatus> status;
  std::vector<bool> learned;  ///< false at k = 0 (no sample offered by the loop)
  std::vector<SampleCounters> counters;
  std::vector<Snapshot> snapshots;  ///< at snapshot_steps(), in order
  GpModel final_model;              ///< the model after the last update
};

/// The steps at which run_online() keeps a snapshot: 0 (the start), the last step of the first
/// period, of the middle one (from 3 periods on) and of the last one.
std::vector<Index> snapshot_steps(const Settings& settings);

/// The online row: fit on start_data(), then learn in the loop over the run.
/// \param hook called at every step after the update (may be empty).
OnlineRun run_online(const Settings& settings, const ProgressCallback& progress = {},
                     const LearnerHook& hook = {});

}  // namespace gpmpc::examples::online
