/// \file
/// The closed-loop runner: any controller applied to a ZohPlant, with recorded trajectories,
/// the paper's metrics (tracking error after k0, cycle time, iterations, time split by phase)
/// and a CSV writer.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <fstream>
#include <functional>
#include <limits>
#include <ostream>
#include <stdexcept>
#include <string>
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
  std::string status;  ///< Free text for logs, e.g. "converged".
};

/// A controller: (k, x(k), reference window r(k+1..k+Np) as ny × Np) → ControllerOutput.
/// Adapters: sim/lpv_controller.hpp (LpvMpc), sim/nmpc_controller.hpp (NmpcController).
using Controller =
    std::function<ControllerOutput(Index k, const VectorXd& state, const MatrixXd& reference)>;

/// The reference r(k) (ny entries) at sample k ≥ 0, written into `r` (arrives sized ny).
using ReferenceGenerator = std::function<void(Index k, Eigen::Ref<VectorXd> r)>;

/// Called every `progress_interval` steps and after the last: (steps done, mean total time
/// per step so far in seconds), e.g. to print a progress line.
using ProgressCallback = std::function<void(Index steps_done, double mean_time_per_step_s)>;

/// Options of run_closed_loop().
struct ClosedLoopSettings {
  Index steps = 0;         ///< Control steps N (inputs u(0..N−1) applied).
  Index horizon = 1;       ///< Np: width of the reference window handed to the controller.
  MatrixXd output_matrix;  ///< C (ny × nx) of the tracking error r − Cx; empty means C = I.
  Index k0 = 0;            ///< The tracking error is measured over k ≥ k0 (transient excluded).
  /// Input held when the controller's first output is rejected (before any input was applied);
  /// empty means zero.
  VectorXd initial_input;
  ProgressCallback progress;     ///< Optional.
  Index progress_interval = 10;  ///< Steps between progress calls (≥ 1).
};

/// Trajectories of a closed-loop run: column k of each matrix is step k = 0..N−1, taken at
/// t(k) = k·Ts: the measured state x(k), the applied input u(k) and the reference r(k).
struct ClosedLoopLog {
  double sampling_period = 0;   ///< Ts
  VectorXd time;                ///< t(k) = k·Ts
  MatrixXd states;              ///< x(k), nx × N
  MatrixXd inputs;              ///< applied u(k), nu × N (always finite)
  MatrixXd references;          ///< r(k), ny × N
  VectorXd final_state;         ///< x(N), after the last input
  std::vector<int> iterations;  ///< per step
  std::vector<double> qp_time_s, simulation_time_s, total_time_s;  ///< per step
  std::vector<bool> ok;             ///< the controller reported success and its input was applied
  std::vector<bool> rejected;       ///< the controller's input was not finite (or threw): held
  std::vector<std::string> status;  ///< the controller's status text (or why it was rejected)
  bool completed = true;            ///< false if the plant state became non-finite (run stopped)

  Index steps() const { return time.size(); }
};

/// The paper's closed-loop figures (Table 1; §5.2), computed by compute_metrics().
struct ClosedLoopMetrics {
  /// max over k0 ≤ k < N of ‖r(k) − C x(k)‖∞ (NaN if no step is at or after k0).
  double tracking_error_max = std::numeric_limits<double>::quiet_NaN();
  double cycle_time_mean_s = 0, cycle_time_max_s = 0;  ///< of total_time_s
  double iterations_mean = 0;
  double iterations_std = 0;  ///< sample standard deviation (N − 1 divisor; 0 for N = 1)
  double qp_time_mean_s = 0, simulation_time_mean_s = 0;  ///< per step
  Index steps = 0;
  Index controller_failures = 0;  ///< steps with ok == false (fallback or rejected)
  Index rejected_inputs = 0;      ///< steps whose input was held (non-finite output or throw)
};

/// Metrics of a recorded run (all steps, except the tracking error: steps k ≥ k0 only).
/// \param output_matrix C (ny × nx); empty means C = I.
/// \throws std::invalid_argument if C does not match the log.
inline ClosedLoopMetrics compute_metrics(const ClosedLoopLog& log, const MatrixXd& output_matrix,
                                         Index k0) {
  const Index n = log.steps();
  const MatrixXd c = output_matrix.size() == 0
                         ? MatrixXd::Identity(log.states.rows(), log.states.rows())
                         : output_matrix;
  if (c.cols() != log.states.rows() || c.rows() != log.references.rows())
    throw std::invalid_argument("compute_metrics: C must be " +
                                std::to_string(log.references.rows()) + " x " +
                                std::to_string(log.states.rows()));
  ClosedLoopMetrics m;
  m.steps = n;
  for (Index k = std::max<Index>(k0, 0); k < n; ++k) {
    const double e = (log.references.col(k) - c * log.states.col(k)).cwiseAbs().maxCoeff();
    m.tracking_error_max = std::isnan(m.tracking_error_max) ? e : std::max(m.tracking_error_max, e);
  }
  if (n == 0) return m;
  double it_sum = 0;
  for (Index k = 0; k < n; ++k) {
    const auto s = std::size_t(k);
    m.cycle_time_mean_s += log.total_time_s[s];
    m.cycle_time_max_s = std::max(m.cycle_time_max_s, log.total_time_s[s]);
    m.qp_time_mean_s += log.qp_time_s[s];
    m.simulation_time_mean_s += log.simulation_time_s[s];
    it_sum += log.iterations[s];
    if (!log.ok[s]) ++m.controller_failures;
    if (log.rejected[s]) ++m.rejected_inputs;
  }
  const double dn = double(n);
  m.cycle_time_mean_s /= dn;
  m.qp_time_mean_s /= dn;
  m.simulation_time_mean_s /= dn;
  m.iterations_mean = it_sum / dn;
  if (n > 1) {  // two-pass variance: no cancellation for near-constant iteration counts
    double ss = 0;
    for (int it : log.iterations) ss += (it - m.iterations_mean) * (it - m.iterations_mean);
    m.iterations_std = std::sqrt(ss / (dn - 1));
  }
  return m;
}

/// A run's log and metrics.
struct ClosedLoopResult {
  ClosedLoopLog log;
  ClosedLoopMetrics metrics;
};

/// Runs N steps: at step k the reference window r(k+1..k+Np) is built from the generator,
/// the controller gets (k, x(k), window), its input is applied to the plant under zero-order
/// hold over [t(k), t(k+1)), and everything is recorded.
///
/// Never applies NaN: if the controller's input is not finite, has the wrong size, or the
/// controller throws, the step is recorded as rejected (ok = false, status says why) and the
/// last applied input (settings.initial_input, or zero, before any) is held instead. A finite
/// fallback input of a controller reporting ok = false is applied as is. If the plant state
/// becomes non-finite the run stops there (log.completed = false).
/// \throws std::invalid_argument on inconsistent sizes or settings.
inline ClosedLoopResult run_closed_loop(ZohPlant& plant, const Controller& controller,
                                        const ReferenceGenerator& reference,
                                        const Eigen::Ref<const VectorXd>& x0,
                                        const ClosedLoopSettings& settings) {
  const Index nx = plant.state_dim(), nu = plant.input_dim(), n = settings.steps;
  const MatrixXd c =
      settings.output_matrix.size() == 0 ? MatrixXd::Identity(nx, nx) : settings.output_matrix;
  const Index ny = c.rows();
  if (!controller) throw std::invalid_argument("run_closed_loop: controller is empty");
  if (!reference) throw std::invalid_argument("run_closed_loop: reference generator is empty");
  if (c.cols() != nx)
    throw std::invalid_argument("run_closed_loop: output matrix must have " + std::to_string(nx) +
                                " columns");
  if (x0.size() != nx || !x0.allFinite())
    throw std::invalid_argument("run_closed_loop: x0 must be finite with " + std::to_string(nx) +
                                " entries");
  if (n < 0 || settings.horizon < 1 || settings.progress_interval < 1)
    throw std::invalid_argument(
        "run_closed_loop: steps >= 0, horizon >= 1 and "
        "progress_interval >= 1 required");
  if (settings.initial_input.size() != 0 &&
      (settings.initial_input.size() != nu || !settings.initial_input.allFinite()))
    throw std::invalid_argument("run_closed_loop: initial_input must be finite with " +
                                std::to_string(nu) + " entries");

  ClosedLoopResult out;
  ClosedLoopLog& log = out.log;
  log.sampling_period = plant.sampling_period();
  log.time.resize(n);
  log.states.resize(nx, n);
  log.inputs.resize(nu, n);
  log.references.resize(ny, n);
  for (auto* v : {&log.qp_time_s, &log.simulation_time_s, &log.total_time_s})
    v->reserve(std::size_t(n));
  log.iterations.reserve(std::size_t(n));
  log.ok.reserve(std::size_t(n));
  log.rejected.reserve(std::size_t(n));
  log.status.reserve(std::size_t(n));

  VectorXd x = x0, x_next(nx), r_now(ny);
  VectorXd held =
      settings.initial_input.size() ? VectorXd(settings.initial_input) : VectorXd::Zero(nu);
  // r(k+1..k+Np) at step k; shifting the previous window left keeps one generator call per
  // step (a generator may be expensive, e.g. an interpolated trajectory file).
  MatrixXd window(ny, settings.horizon);
  auto fill = [&](Index k, Eigen::Ref<VectorXd> r) {
    reference(k, r);
    if (!r.allFinite())
      throw std::invalid_argument("run_closed_loop: reference r(" + std::to_string(k) +
                                  ") is not finite");
  };
  if (n > 0) {
    fill(0, r_now);
    for (Index i = 0; i < settings.horizon; ++i) fill(i + 1, window.col(i));
  }
  double time_sum = 0;
  Index done = 0;
  for (Index k = 0; k < n; ++k) {
    if (k > 0) {
      r_now = window.col(0);
      for (Index i = 0; i + 1 < settings.horizon; ++i) window.col(i) = window.col(i + 1);
      fill(k + settings.horizon, window.col(settings.horizon - 1));
    }
    const double t = double(k) * log.sampling_period;  // not accumulated: no drift
    ControllerOutput o;
    bool rejected = false;
    const auto start = std::chrono::steady_clock::now();
    try {
      o = controller(k, x, window);
    } catch (const std::exception& e) {
      rejected = true;
      o = ControllerOutput{};
      o.status = std::string("controller threw: ") + e.what();
    }
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (!rejected && (o.input.size() != nu || !o.input.allFinite())) {
      rejected = true;
      o.status = "rejected non-finite or mis-sized input (" + o.status + "); last input held";
    }
    if (!rejected) held = o.input;
    const double total = o.total_time_s > 0 ? o.total_time_s : wall;

    log.time[k] = t;
    log.states.col(k) = x;
    log.inputs.col(k) = held;
    log.references.col(k) = r_now;
    log.iterations.push_back(o.iterations);
    log.qp_time_s.push_back(o.qp_time_s);
    log.simulation_time_s.push_back(o.simulation_time_s);
    log.total_time_s.push_back(total);
    log.ok.push_back(o.ok && !rejected);
    log.rejected.push_back(rejected);
    log.status.push_back(std::move(o.status));
    time_sum += total;
    done = k + 1;

    plant.step(t, x, held, x_next);
    x.swap(x_next);
    if (settings.progress && (done % settings.progress_interval == 0 || done == n))
      settings.progress(done, time_sum / double(done));
    if (!x.allFinite()) {
      log.completed = false;
      break;
    }
  }
  if (done < n) {  // stopped early: keep the recorded steps only
    log.time.conservativeResize(done);
    log.states.conservativeResize(nx, done);
    log.inputs.conservativeResize(nu, done);
    log.references.conservativeResize(ny, done);
    if (settings.progress && done % settings.progress_interval != 0)
      settings.progress(done, time_sum / double(done));
  }
  log.final_state = x;
  out.metrics = compute_metrics(log, c, settings.k0);
  return out;
}

/// Writes the log as CSV, one row per step:
/// `k,t,x1..x<nx>,u1..u<nu>,r1..r<ny>,iterations,qp_time_s,simulation_time_s,total_time_s`.
/// Numbers are written with 17 significant digits, so that reading them back with strtod
/// reproduces every double bit for bit.
inline void write_csv(std::ostream& os, const ClosedLoopLog& log) {
  const Index nx = log.states.rows(), nu = log.inputs.rows(), ny = log.references.rows();
  os << "k,t";
  for (Index i = 0; i < nx; ++i) os << ",x" << i + 1;
  for (Index i = 0; i < nu; ++i) os << ",u" << i + 1;
  for (Index i = 0; i < ny; ++i) os << ",r" << i + 1;
  os << ",iterations,qp_time_s,simulation_time_s,total_time_s\n";
  const auto old_precision = os.precision(std::numeric_limits<double>::max_digits10);
  const auto old_flags = os.flags();
  os.unsetf(std::ios::floatfield);  // shortest of %e / %f at 17 digits: round-trips
  for (Index k = 0; k < log.steps(); ++k) {
    const auto s = std::size_t(k);
    os << k << ',' << log.time[k];
    for (Index i = 0; i < nx; ++i) os << ',' << log.states(i, k);
    for (Index i = 0; i < nu; ++i) os << ',' << log.inputs(i, k);
    for (Index i = 0; i < ny; ++i) os << ',' << log.references(i, k);
    os << ',' << log.iterations[s] << ',' << log.qp_time_s[s] << ',' << log.simulation_time_s[s]
       << ',' << log.total_time_s[s] << '\n';
  }
  os.precision(old_precision);
  os.flags(old_flags);
}

/// write_csv() to a file.
/// \throws std::runtime_error if the file cannot be written.
inline void write_csv(const std::string& path, const ClosedLoopLog& log) {
  std::ofstream f(path);
  if (!f) throw std::runtime_error("write_csv: cannot open " + path);
  write_csv(f, log);
  if (!f) throw std::runtime_error("write_csv: failed writing " + path);
}

}  // namespace gpmpc
