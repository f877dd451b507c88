/// \file
/// The closed-loop runner: any controller applied to a ZohPlant, with recorded trajectories,
/// the paper's metrics (tracking error after k0, cycle time, iterations, time split by phase)
/// and a CSV writer.
#pragma once

#include <functional>
#include <iosfwd>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "gpmpc/sim/plant.hpp"

namespace gpmpc {

/// What a controller returns at one control step.
struct ControllerOutput {
  VectorXd input;                ///< u(k), nu entries.
  int iterations = 0;            ///< QPs (LPV-MPC) or NLP iterations (Ipopt) of this step.
  double qp_time_s = 0;          ///< Time spent building and solving QPs (0 if none).
  double simulation_time_s = 0;  ///< Time spent propagating the model (12) (0 if none).
  /// The controller's own cycle time; if ≤ 0 the runner uses its wall-clock time of the call.
  double total_time_s = 0;
  bool ok = true;  ///< False if the controller fell back (its input is still applied if finite).
  /// False if an iterative controller stopped short of its convergence test (e.g. LPV-MPC at
  /// nloop): its input is a regular one (ok stays true), but the step is counted apart.
  bool converged = true;
  std::string status;  ///< Free text for logs, e.g. "converged".
};

/// A controller as the closed-loop runner sees it: a step function (k, x(k), reference window
/// r(k+1..k+Np) as ny × Np) → ControllerOutput and, when it knows them, the horizon Np of the
/// window it expects and the output matrix C whose output it tracks. make_controller() of
/// sim/lpv_mpc_adapter.hpp and sim/nmpc_controller_adapter.hpp fills both from the MPC problem; any
/// other callable converts implicitly, knowing neither.
class Controller {
 public:
  /// The step: (k, x(k), reference window) → ControllerOutput.
  using StepFunction =
      std::function<ControllerOutput(Index k, const VectorXd& state, const MatrixXd& reference)>;

  Controller() = default;
  /// A callable (k, x, window) → ControllerOutput; Np and C then come from the settings.
  template <typename F,
            typename = std::enable_if_t<!std::is_same_v<std::decay_t<F>, Controller> &&
                                        std::is_invocable_r_v<ControllerOutput, F&, Index,
                                                              const VectorXd&, const MatrixXd&>>>
  Controller(F step) : step_(std::move(step)) {}  // NOLINT: implicit, as std::function
  /// \param step          the controller's step.
  /// \param horizon       Np ≥ 1 of the reference window the controller expects.
  /// \param output_matrix C (ny × nx) of the tracked output.
  /// \throws std::invalid_argument if horizon < 1 or C is empty.
  Controller(StepFunction step, Index horizon, MatrixXd output_matrix)
      : step_(std::move(step)), horizon_(horizon), output_matrix_(std::move(output_matrix)) {
    if (horizon_ < 1) throw std::invalid_argument("Controller: horizon must be >= 1");
    if (output_matrix_.size() == 0)
      throw std::invalid_argument("Controller: the output matrix C is empty");
  }

  /// One step at x(k) = state with the reference window (ny × Np).
  ControllerOutput operator()(Index k, const VectorXd& state, const MatrixXd& reference) const {
    return step_(k, state, reference);
  }
  /// Whether there is a step to call (false when default-constructed).
  explicit operator bool() const { return static_cast<bool>(step_); }
  Index horizon() const { return horizon_; }  ///< Np, or 0 if the controller does not say.
  /// C (ny × nx), or empty if the controller does not say.
  const MatrixXd& output_matrix() const { return output_matrix_; }

 private:
  StepFunction step_;
  Index horizon_ = 0;
  MatrixXd output_matrix_;
};

/// The reference r(k) (ny entries) at sample k ≥ 0, written into `r` (arrives sized ny).
using ReferenceGenerator = std::function<void(Index k, Eigen::Ref<VectorXd> r)>;

/// Called every `progress_interval` steps and after the last: (steps done, mean total time
/// per step so far in seconds), e.g. to print a progress line.
using ProgressCallback = std::function<void(Index steps_done, double mean_time_per_step_s)>;

/// Options of run_closed_loop().
struct ClosedLoopSettings {
  Index steps = 0;  ///< Control steps N (inputs u(0..N−1) applied).
  /// Np, the width of the reference window handed to the controller; 0: the controller's.
  Index horizon = 0;
  /// C (ny × nx) of the tracking error r − Cx; empty: the controller's, or I if it has none.
  MatrixXd output_matrix;
  Index k0 = 0;  ///< The tracking error is measured over k ≥ k0 (transient excluded).
  /// Input held when the controller's first output is rejected (before any input was applied);
  /// empty means zero.
  VectorXd initial_input;
  ProgressCallback progress;     ///< Optional.
  Index progress_interval = 10;  ///< Steps between progress calls (≥ 1).
};

/// Trajectories of a closed-loop run: column k of each matrix is step k = 0..N−1, taken at
/// t(k) = k·Ts: the measured state x(k), the applied input u(k) and the reference r(k).
struct ClosedLoopLog {
  double sampling_period = 0;             ///< Ts
  VectorXd time;                          ///< t(k) = k·Ts
  MatrixXd states;                        ///< x(k), nx × N
  MatrixXd inputs;                        ///< applied u(k), nu × N (always finite)
  MatrixXd references;                    ///< r(k), ny × N
  VectorXd final_state;                   ///< x(N), after the last input
  std::vector<int> iterations;            ///< per step
  std::vector<double> qp_time_s;          ///< per step, the controller's solve
  std::vector<double> simulation_time_s;  ///< per step, the plant's integration
  std::vector<double> total_time_s;       ///< per step, the whole cycle
  std::vector<bool> ok;             ///< the controller reported success and its input was applied
  std::vector<bool> rejected;       ///< the controller's input was not finite (or threw): held
  std::vector<bool> converged;      ///< the controller reported convergence (see ControllerOutput)
  std::vector<std::string> status;  ///< the controller's status text (or why it was rejected)
  bool completed = true;            ///< false if the plant state became non-finite (run stopped)

  Index steps() const { return time.size(); }  ///< Number of steps recorded.
};

/// The paper's closed-loop figures (Table 1; §5.2), computed by compute_metrics().
struct ClosedLoopMetrics {
  /// max over k0 ≤ k < N of ‖r(k) − C x(k)‖∞ (NaN if no step is at or after k0).
  double tracking_error_max = std::numeric_limits<double>::quiet_NaN();
  double cycle_time_mean_s = 0;  ///< mean of total_time_s
  double cycle_time_max_s = 0;   ///< max of total_time_s
  /// The 99th percentile of total_time_s (nearest rank: the ⌈0.99·n⌉-th smallest), the
  /// cycle a real-time budget has to hold for all but 1 % of the steps.
  double cycle_time_p99_s = 0;
  double iterations_mean = 0;         ///< mean of the iterations per step
  double iterations_std = 0;          ///< sample standard deviation (N − 1 divisor; 0 for N = 1)
  double qp_time_mean_s = 0;          ///< mean of qp_time_s
  double simulation_time_mean_s = 0;  ///< mean of simulation_time_s
  Index steps = 0;                    ///< N, the steps of the log
  Index controller_failures = 0;      ///< steps with ok == false (fallback or rejected)
  Index rejected_inputs = 0;          ///< steps whose input was held (non-finite output or throw)
  /// Steps with ok == true but converged == false (an iteration that stopped at its limit);
  /// fallbacks are counted in controller_failures only.
  Index not_converged_steps = 0;
};

/// Metrics of a recorded run (all steps, except the tracking error: steps k ≥ k0 only).
/// \param log the run's record.
/// \param output_matrix C (ny × nx); empty means C = I.
/// \param k0 the first step of the tracking error (the transient before it is left out).
/// \throws std::invalid_argument if C does not match the log.
ClosedLoopMetrics compute_metrics(const ClosedLoopLog& log, const MatrixXd& output_matrix,
                                  Index k0);

/// A run's log and metrics.
struct ClosedLoopResult {
  ClosedLoopLog log;          ///< What every step did.
  ClosedLoopMetrics metrics;  ///< compute_metrics() of the log.
};

/// Runs N steps: at step k the reference window r(k+1..k+Np) is built from the generator,
/// the controller gets (k, x(k), window), its input is applied to the plant under zero-order
/// hold over [t(k), t(k+1)), and everything is recorded.
///
/// Np and C are the controller's (Controller::horizon(), Controller::output_matrix()) unless
/// the settings give them; given in both, they must agree.
///
/// Never applies NaN: if the controller's input is not finite, has the wrong size, or the
/// controller throws, the step is recorded as rejected (ok = false, status says why) and the
/// last applied input (settings.initial_input, or zero, before any) is held instead. A finite
/// fallback input of a controller reporting ok = false is applied as is. If the plant state
/// becomes non-finite the run stops there (log.completed = false).
/// \throws std::invalid_argument on inconsistent sizes or settings, naming them.
ClosedLoopResult run_closed_loop(ZohPlant& plant, const Controller& controller,
                                 const ReferenceGenerator& reference,
                                 const Eigen::Ref<const VectorXd>& x0,
                                 const ClosedLoopSettings& settings);

/// Writes the log as CSV, one row per step:
/// `k,t,x1..x<nx>,u1..u<nu>,r1..r<ny>,iterations,qp_time_s,simulation_time_s,total_time_s`.
/// Numbers are written with 17 significant digits, so that reading them back with strtod
/// reproduces every double bit for bit.
void write_csv(std::ostream& os, const ClosedLoopLog& log);

/// write_csv() to a file.
/// \throws std::runtime_error if the file cannot be written.
void write_csv(const std::string& path, const ClosedLoopLog& log);

}  // namespace gpmpc
