/// \file
/// Learning in the loop: measured transitions (x(k), u(k), x(k+1)) become training samples
/// through the ResidualMap of offline fitting, enter budgeted online GP outputs, and are
/// written into the GpModel the controllers propagate, in place; optionally, the kernel
/// hyperparameters are re-trained in a background thread on a window of recent transitions
/// (docs/online.md).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "gpmpc/gp/online.hpp"
#include "gpmpc/gp/training.hpp"
#include "gpmpc/model/gp_system.hpp"
#include "gpmpc/model/residual_data.hpp"

namespace gpmpc {

/// Settings of TransitionLearner's re-training of the kernel hyperparameters (off by
/// default). Every `period` learn() calls a job starts in a background thread: it maximises
/// the marginal likelihood (4) of each output on the last `window` transitions (with the
/// output's scaling, which stays fixed) and re-factorises the output's dictionary under the
/// new hyperparameters. The learn() call after the job has finished swaps the result in,
/// re-offers the transitions that arrived meanwhile, and writes the model: O(1) for the swap
/// and O(m²) per re-offered transition, without allocation; a step never waits for a job.
struct RetrainingSettings {
  /// learn() calls from the start of one job to the start of the next (when the previous one
  /// has been swapped in); 0 turns re-training off, and no thread is started.
  Index period = 0;
  /// The most recent transitions the hyperparameters are trained on (storage fixed at setup).
  /// The transitions a job outruns must fit in it too: a job during which more arrive is
  /// discarded. ≥ training.min_points.
  Index window = 300;
  /// As offline fitting (fit_model()): starts, iterations, bounds.
  TrainingSettings training;
  /// The training a job runs on one output's window (inputs N × D, normalised targets N), in
  /// the background thread; empty: train_hyperparameters() with `training`. Replace it for
  /// a training of your own (priors, another optimiser); an exception it throws fails the
  /// job with its message.
  std::function<TrainingResult(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                               const Eigen::Ref<const VectorXd>& targets)>
      trainer;
};

/// What re-training did since the learner was built.
struct RetrainingCounters {
  long started = 0;  ///< Jobs handed to the background thread.
  long swapped = 0;  ///< Jobs whose hyperparameters entered the model.
  /// Jobs that failed: training refused the window (e.g. too few distinct inputs) or the
  /// re-factorised dictionary failed fit_model()'s check. The model kept its hyperparameters;
  /// TransitionLearner::retraining_failure() says why.
  long failed = 0;
  /// Jobs outrun by the stream: more transitions arrived during the job than the window
  /// holds, so what was learned meanwhile could not be re-offered. The model kept its
  /// hyperparameters.
  long discarded = 0;
  long reoffered = 0;  ///< Transitions re-offered to re-trained outputs at the swaps.
};

namespace detail {
class RetrainingWorker;
}

/// Turns each measured transition of the plant into one training sample per GP output of a
/// GpSystem and keeps the system's model up to date with what was learned:
///   (w̃, z) = ResidualMap::sample(x, u, x⁺),  w̃ = S·(x, u), z = Bd⁺ (x⁺ − f(x, u)),
/// the map residual_training_data() uses offline, so that online and offline samples agree.
/// Output i is offered (w̃, zi) under its own BudgetedGpOutput (admission, outlier rejection,
/// eviction); every output that admitted its sample is copied into the model in place
/// (OnlineGpOutput::copy_to), which advances the model's revision: every LpvMpc,
/// NmpcController, Propagator or MomentEvaluator of the model uses the updated posterior from
/// its next evaluation on (the next control step).
///
/// With RetrainingSettings::period > 0 the kernel hyperparameters are also re-trained, in a
/// background thread, on a window of recent transitions (see RetrainingSettings); a job that
/// fails or is outrun leaves the model as it was and is counted (retraining()).
///
/// learn() costs O(m² + mD) per output (plus O(m²) per re-offered transition when a job is
/// swapped in), never allocates, never blocks and never throws. Not thread-safe: call it
/// between control steps, on the thread that steps the controllers.
class TransitionLearner {
 public:
  /// \param model    the GP the system propagates (the object behind system.gp()); the
  ///                 learner starts from its outputs and writes them. Must outlive the learner.
  /// \param system   a system with a GP (f, Bd and S give the residual map).
  /// \param settings the budget and the admission thresholds of every output.
  /// \param retraining the background re-training of the hyperparameters (off by default).
  /// Reserves `model` for settings.budget points per output (GpModel::reserve): build the
  /// learner before the controllers and propagators of the system, whose buffers are sized for
  /// the capacity they see, or reserve the model yourself first.
  /// \throws std::invalid_argument if `model` is not the system's GP, or as ResidualMap and
  ///         BudgetedGpOutput do (a Bd that is not injective, a budget below an output's
  ///         dictionary), or if retraining.period < 0 or retraining.window is below
  ///         max(2, retraining.training.min_points).
  TransitionLearner(GpModel& model, const GpSystem& system, const BudgetSettings& settings,
                    const RetrainingSettings& retraining = {});
  /// Stops the re-training thread, if any; a job in flight is finished first, so this may take
  /// as long as one training.
  ~TransitionLearner();
  TransitionLearner(TransitionLearner&&) noexcept;             ///< Moves the learner.
  TransitionLearner& operator=(TransitionLearner&&) noexcept;  ///< Moves the learner.

  /// Learns from the transition x(k), u(k) → x(k+1). A transition the map refuses (a NaN or
  /// Inf, a wrong size, f(x, u) not finite) is offered as a non-finite sample, so every output
  /// rejects and counts it (not_finite) and nothing learned is lost.
  /// \returns the status of each output's offer (nz entries), valid until the next call.
  const std::vector<SampleStatus>& learn(const Eigen::Ref<const VectorXd>& state,
                                         const Eigen::Ref<const VectorXd>& input,
                                         const Eigen::Ref<const VectorXd>& next_state);

  /// What re-training did (all zero when it is off).
  const RetrainingCounters& retraining() const { return retraining_counters_; }
  /// Why the last failed job failed (empty if none has); valid until the next failure.
  const std::string& retraining_failure() const { return retraining_failure_; }
  /// Blocks until the re-training job in flight, if any, has finished; the next learn() then
  /// swaps it in. For tests and offline replays: never call it in a control loop.
  void wait_for_retraining() const;

  /// Output i's learner (its dictionary, counters and settings).
  const BudgetedGpOutput& output(Index i) const { return outputs_[static_cast<std::size_t>(i)]; }
  Index output_dim() const { return static_cast<Index>(outputs_.size()); }  ///< nz.
  /// The map from transitions to samples (that of offline fitting, for the same system).
  const ResidualMap& residual_map() const { return map_; }
  /// The sample of the last learn(): w̃ (D) and z (nz; NaN if the map refused the transition).
  const VectorXd& last_gp_input() const { return gp_input_; }
  const VectorXd& last_target() const { return target_; }  ///< See last_gp_input().

 private:
  GpModel* model_;
  ResidualMap map_;
  std::vector<BudgetedGpOutput> outputs_;
  std::vector<SampleStatus> statuses_;
  VectorXd gp_input_, target_;
  RetrainingCounters retraining_counters_;
  std::string retraining_failure_;
  std::unique_ptr<detail::RetrainingWorker> retraining_;  // null when re-training is off
};

}  // namespace gpmpc
