// The closed-loop runner, its metrics and its CSV writer.
#include "gpmpc/sim/closed_loop.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <fstream>
#include <ostream>

namespace gpmpc {
namespace {

// Np: the settings' or the controller's; both given, they must agree.
Index resolve_horizon(const Controller& controller, const ClosedLoopSettings& settings) {
  const Index own = controller.horizon(), asked = settings.horizon;
  if (asked < 0) throw std::invalid_argument("run_closed_loop: horizon must be >= 1");
  if (asked > 0 && own > 0 && asked != own)
    throw std::invalid_argument(
        "run_closed_loop: ClosedLoopSettings::horizon = " + std::to_string(asked) +
        " but the controller's horizon is " + std::to_string(own) +
        " (leave the setting 0 to use the controller's)");
  if (asked == 0 && own == 0)
    throw std::invalid_argument(
        "run_closed_loop: the horizon is unknown: set ClosedLoopSettings::horizon, or build the "
        "controller with make_controller(), which knows it");
  return asked > 0 ? asked : own;
}

// C: the settings', else the controller's, else I; both given, they must agree.
MatrixXd resolve_output_matrix(const Controller& controller, const ClosedLoopSettings& settings,
                               Index nx) {
  const MatrixXd& own = controller.output_matrix();
  const MatrixXd& asked = settings.output_matrix;
  if (asked.size() != 0 && own.size() != 0 &&
      (asked.rows() != own.rows() || asked.cols() != own.cols() || asked != own))
    throw std::invalid_argument(
        "run_closed_loop: ClosedLoopSettings::output_matrix differs from the controller's C "
        "(leave it empty to use the controller's)");
  if (asked.size() != 0) return asked;
  if (own.size() != 0) return own;
  return MatrixXd::Identity(nx, nx);
}

}  // namespace

/// Metrics of a recorded run (all steps, except the tracking error: steps k ≥ k0 only).
/// \param output_matrix C (ny × nx); empty means C = I.
/// \throws std::invalid_argument if C does not match the log.
ClosedLoopMetrics compute_metrics(const ClosedLoopLog& log, const MatrixXd& output_matrix,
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
    if (log.ok[s] && s < log.converged.size() && !log.converged[s]) ++m.not_converged_steps;
  }
  const double dn = double(n);
  m.cycle_time_mean_s /= dn;
  std::vector<double> times = log.total_time_s;
  const auto rank = std::size_t(std::ceil(0.99 * dn)) - 1;
  std::nth_element(times.begin(), times.begin() + std::ptrdiff_t(rank), times.end());
  m.cycle_time_p99_s = times[rank];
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
ClosedLoopResult run_closed_loop(ZohPlant& plant, const Controller& controller,
                                 const ReferenceGenerator& reference,
                                 const Eigen::Ref<const VectorXd>& x0,
                                 const ClosedLoopSettings& settings) {
  const Index nx = plant.state_dim(), nu = plant.input_dim(), n = settings.steps;
  if (!controller) throw std::invalid_argument("run_closed_loop: controller is empty");
  const Index horizon = resolve_horizon(controller, settings);
  const MatrixXd c = resolve_output_matrix(controller, settings, nx);
  const Index ny = c.rows();
  if (!reference) throw std::invalid_argument("run_closed_loop: reference generator is empty");
  if (c.cols() != nx)
    throw std::invalid_argument("run_closed_loop: output matrix must have " + std::to_string(nx) +
                                " columns");
  if (x0.size() != nx || !x0.allFinite())
    throw std::invalid_argument("run_closed_loop: x0 must be finite with " + std::to_string(nx) +
                                " entries");
  if (n < 0 || settings.progress_interval < 1)
    throw std::invalid_argument("run_closed_loop: steps >= 0 and progress_interval >= 1 required");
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
  log.converged.reserve(std::size_t(n));
  log.status.reserve(std::size_t(n));

  VectorXd x = x0, x_next(nx), r_now(ny);
  VectorXd held =
      settings.initial_input.size() ? VectorXd(settings.initial_input) : VectorXd::Zero(nu);
  // r(k+1..k+Np) at step k; shifting the previous window left keeps one generator call per
  // step (a generator may be expensive, e.g. an interpolated trajectory file).
  MatrixXd window(ny, horizon);
  auto fill = [&](Index k, Eigen::Ref<VectorXd> r) {
    reference(k, r);
    if (!r.allFinite())
      throw std::invalid_argument("run_closed_loop: reference r(" + std::to_string(k) +
                                  ") is not finite");
  };
  if (n > 0) {
    fill(0, r_now);
    for (Index i = 0; i < horizon; ++i) fill(i + 1, window.col(i));
  }
  double time_sum = 0;
  Index done = 0;
  for (Index k = 0; k < n; ++k) {
    if (k > 0) {
      r_now = window.col(0);
      for (Index i = 0; i + 1 < horizon; ++i) window.col(i) = window.col(i + 1);
      fill(k + horizon, window.col(horizon - 1));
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
    log.converged.push_back(o.converged);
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
void write_csv(std::ostream& os, const ClosedLoopLog& log) {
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
void write_csv(const std::string& path, const ClosedLoopLog& log) {
  std::ofstream f(path);
  if (!f) throw std::runtime_error("write_csv: cannot open " + path);
  write_csv(f, log);
  if (!f) throw std::runtime_error("write_csv: failed writing " + path);
}

}  // namespace gpmpc
