#include "online/online.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <stdexcept>

#include "common/program.hpp"
#include "gpmpc/gp/fit.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/sim/lpv_mpc_adapter.hpp"

namespace gpmpc::examples::online {

BudgetSettings default_budget() {
  BudgetSettings b;
  b.budget = 40;
  b.variance_threshold = 0.01;
  b.error_threshold = 2.0;
  b.outlier_threshold = 6.0;
  return b;
}

Index steps_per_period(const Settings& settings) {
  const double ratio = kReferencePeriod / settings.vanderpol.sampling_period;
  const double steps = std::round(ratio);
  if (steps < 1 || std::abs(ratio - steps) > 1e-9 * ratio)
    throw std::invalid_argument("the reference period (7 s) is not a whole number of Ts");
  return static_cast<Index>(steps);
}

Index total_steps(const Settings& settings) {
  if (settings.periods < 1) throw std::invalid_argument("periods must be >= 1");
  return settings.periods * steps_per_period(settings);
}

vanderpol::TrainingData start_data(const Settings& settings) {
  const vanderpol::Settings& v = settings.vanderpol;
  if (settings.start_points < 2 || settings.start_points > v.training_points)
    throw std::invalid_argument("start_points must be in [2, training_points]");
  const vanderpol::TrainingData all =
      vanderpol::make_training_data(v.training_points, v.noise_variance, v.seed);
  return {all.velocity.head(settings.start_points), all.target.head(settings.start_points)};
}

GpModel fit_start_model(const vanderpol::TrainingData& data, const Settings& settings) {
  // The floor is relative to the scale s of the targets that the training computes: their
  // sample standard deviation.
  const VectorXd& y = data.target;
  const double spread =
      std::sqrt((y.array() - y.mean()).square().sum() / double(std::max<Index>(y.size() - 1, 1)));
  if (!(spread > 0)) throw std::invalid_argument("fit_start_model: the targets are constant");
  FitSettings options;
  options.training.restarts = 4;  // as vanderpol::fit_friction_model()
  options.training.min_noise_ratio = settings.start_noise_std / spread;
  options.dictionary.variance_threshold = 0;  // keep every point
  const RowMatrixX<double> inputs = data.velocity;
  return fit_model(inputs, y, options);
}

PeriodErrors period_errors(const ClosedLoopLog& log, const MatrixXd& output_matrix,
                           Index steps_per_period) {
  const Index n = log.steps();
  const MatrixXd c = output_matrix.size()
                         ? output_matrix
                         : MatrixXd::Identity(log.states.rows(), log.states.rows());
  if (c.cols() != log.states.rows() || c.rows() != log.references.rows() ||
      log.states.cols() != n || log.references.cols() != n)
    throw std::invalid_argument("period_errors: C, the states and the references disagree");
  if (steps_per_period < 1 || steps_per_period > n)
    throw std::invalid_argument("period_errors: a period must have 1 to N steps");
  struct Errors {
    double max = 0, rms = 0;
  };
  auto errors = [&](Index begin, Index end) {
    Errors e;
    for (Index k = begin; k < end; ++k) {
      const double ek = (log.references.col(k) - c * log.states.col(k)).cwiseAbs().maxCoeff();
      e.max = std::max(e.max, ek);
      e.rms += ek * ek;
    }
    e.rms = std::sqrt(e.rms / double(end - begin));
    return e;
  };
  const Errors first = errors(0, steps_per_period), last = errors(n - steps_per_period, n);
  return {first.max, last.max, first.rms, last.rms};
}

double friction_error_max(const GpOutput& gp, double v_min, double v_max) {
  if (!(std::isfinite(v_min) && std::isfinite(v_max) && v_min <= v_max))
    throw std::invalid_argument("friction_error_max: need finite v_min <= v_max");
  const Index points = static_cast<Index>(std::ceil((v_max - v_min) / 0.01)) + 1;
  VectorXd w(1);
  double e = 0;
  for (Index i = 0; i < points; ++i) {
    w[0] = i + 1 < points ? v_min + 0.01 * double(i) : v_max;
    e = std::max(e, std::abs(gp.mean(w) - vanderpol::friction(w[0])));
  }
  return e;
}

namespace {

vanderpol::Settings loop_settings(const Settings& settings) {
  vanderpol::Settings s = settings.vanderpol;
  s.steps = total_steps(settings);
  return s;
}

void add_period_errors(ControllerRun& run, const Settings& settings) {
  const PeriodErrors e = period_errors(run.result.log, MatrixXd(), steps_per_period(settings));
  run.extra["tracking_error_max_first_period"] = e.first;
  run.extra["tracking_error_max_last_period"] = e.last;
  run.extra["tracking_error_rms_first_period"] = e.first_rms;
  run.extra["tracking_error_rms_last_period"] = e.last_rms;
}

// The friction error of `gp` over the velocities the run visited.
double visited_friction_error(const GpOutput& gp, const ClosedLoopLog& log) {
  return friction_error_max(gp, log.states.row(1).minCoeff(), log.states.row(1).maxCoeff());
}

}  // namespace

ControllerRun run_offline(const Settings& settings, const ProgressCallback& progress) {
  const vanderpol::Settings s = loop_settings(settings);
  const auto start = std::chrono::steady_clock::now();
  const auto data = vanderpol::make_training_data(s.training_points, s.noise_variance, s.seed);
  auto gp = std::make_shared<const GpModel>(vanderpol::fit_friction_model(data));
  const double offline_s = seconds_since(start);
  const GpSystem system = vanderpol::make_system(gp, s.sampling_period);
  const MpcProblem problem = vanderpol::make_problem(system, s);
  ControllerRun run = vanderpol::run_controller(kOfflineName, problem, s, progress);
  run.offline_time_s = offline_s;
  add_period_errors(run, settings);
  run.extra["friction_error_max"] = visited_friction_error(gp->output(0), run.result.log);
  return run;
}

std::vector<Index> snapshot_steps(const Settings& settings) {
  const Index period = steps_per_period(settings), n = total_steps(settings);
  std::vector<Index> steps = {0, period - 1};
  if (settings.periods >= 3) steps.push_back((settings.periods + 1) / 2 * period - 1);
  steps.push_back(n - 1);
  steps.erase(std::unique(steps.begin(), steps.end()), steps.end());
  return steps;
}

OnlineRun run_online(const Settings& settings, const ProgressCallback& progress,
                     const LearnerHook& hook) {
  const vanderpol::Settings s = loop_settings(settings);
  const Index steps = s.steps;
  OnlineRun out;
  out.run.name = kOnlineName;

  const auto start = std::chrono::steady_clock::now();
  out.start = start_data(settings);
  // The learner writes into this object; the system, and through it the controller, read it
  // by the shared_ptr<const GpModel> they hold.
  auto gp = std::make_shared<GpModel>(fit_start_model(out.start, settings));
  const GpSystem system = vanderpol::make_system(gp, s.sampling_period);
  // Before the controller: the learner reserves the model for `budget` points, and the
  // controller's evaluators size their buffers for the capacity they see when built.
  TransitionLearner learner(*gp, system, settings.budget, settings.retraining);
  const MpcProblem problem = vanderpol::make_problem(system, s);
  LpvMpc lpv(problem, vanderpol::lpv_settings(s, kOfflineName));
  out.run.offline_time_s = seconds_since(start);

  const auto n = static_cast<std::size_t>(steps);
  out.update_time_s.assign(n, 0.0);
  out.dictionary_size.assign(n, 0);
  out.status.assign(n, SampleStatus::admitted);
  out.learned.assign(n, false);
  out.counters.assign(n, SampleCounters{});
  const std::vector<Index> snapshot_at = snapshot_steps(settings);
  out.snapshots.reserve(snapshot_at.size());

  // The previous step's measured state and applied input: the transition of step k is
  // x(k−1), u(k−1) → x(k). The runner applies the controller's input when it is finite and
  // holds the last applied one (zero before any) otherwise; so does u_prev.
  VectorXd x_prev = VectorXd::Zero(2), u_prev = VectorXd::Zero(1);
  const Controller lpv_controller = make_controller(lpv);
  const Controller controller(
      [&](Index k, const VectorXd& x, const MatrixXd& reference) {
        const auto i = static_cast<std::size_t>(k);
        double update_s = 0;
        if (k > 0) {
          const auto t0 = std::chrono::steady_clock::now();
          const SampleStatus status = learner.learn(x_prev, u_prev, x)[0];
          update_s = seconds_since(t0);
          out.status[i] = status;
          out.learned[i] = true;
        }
        if (hook) hook(k, learner);
        out.update_time_s[i] = update_s;
        out.dictionary_size[i] = gp->output(0).size();
        out.counters[i] = learner.output(0).counters();
        // A copy allocates: at a few steps, outside the timed part.
        if (std::find(snapshot_at.begin(), snapshot_at.end(), k) != snapshot_at.end())
          out.snapshots.push_back({k, gp->output(0)});

        ControllerOutput o = lpv_controller(k, x, reference);
        o.total_time_s += update_s;  // time per input includes the update
        x_prev = x;
        if (o.input.size() == u_prev.size() && o.input.allFinite()) u_prev = o.input;
        return o;
      },
      lpv_controller.horizon(), lpv_controller.output_matrix());

  ZohPlant plant = vanderpol::make_plant(s.sampling_period);
  ClosedLoopSettings loop;
  loop.steps = steps;
  loop.horizon = s.horizon;
  loop.progress = progress;
  const double ts = s.sampling_period;
  out.run.result = run_closed_loop(
      plant, controller,
      [ts](Index k, Eigen::Ref<VectorXd> r) { r = vanderpol::reference_at(ts * k); },
      vanderpol::reference_at(0.0), loop);
  out.final_model = *gp;

  // The figures of the learner (summary.json): updates are the steps k ≥ 1.
  add_period_errors(out.run, settings);
  double update_sum = 0, update_max = 0;
  Index updates = 0;
  for (std::size_t k = 0; k < out.update_time_s.size(); ++k) {
    if (!out.learned[k]) continue;
    update_sum += out.update_time_s[k];
    update_max = std::max(update_max, out.update_time_s[k]);
    ++updates;
  }
  const SampleCounters& c = learner.output(0).counters();
  auto& extra = out.run.extra;
  extra["friction_error_max_start"] =
      visited_friction_error(out.snapshots.front().gp, out.run.result.log);
  extra["friction_error_max"] = visited_friction_error(gp->output(0), out.run.result.log);
  extra["dictionary_size_start"] = double(out.start.velocity.size());
  extra["dictionary_size_final"] = double(gp->output(0).size());
  extra["dictionary_budget"] = double(settings.budget.budget);
  extra["update_time_mean_s"] = updates > 0 ? update_sum / double(updates) : 0.0;
  extra["update_time_max_s"] = update_max;
  extra["samples_offered"] = double(c.offered);
  extra["samples_admitted"] = double(c.admitted);
  extra["samples_evicted"] = double(c.evicted);
  extra["samples_not_informative"] = double(c.not_informative);
  // Rejected: what the learner refused to learn from (a measurement it distrusts or cannot
  // add), as opposed to a sample it did not need (not informative).
  extra["samples_rejected"] = double(c.not_finite + c.outliers + c.refused);
  extra["samples_outliers"] = double(c.outliers);
  extra["samples_not_finite"] = double(c.not_finite);
  extra["samples_refused"] = double(c.refused);
  if (settings.retraining.period > 0) {
    const RetrainingCounters& r = learner.retraining();
    extra["retraining_started"] = double(r.started);
    extra["retraining_swapped"] = double(r.swapped);
    extra["retraining_failed"] = double(r.failed);
    extra["retraining_discarded"] = double(r.discarded);
    extra["retraining_reoffered"] = double(r.reoffered);
  }
  return out;
}

}  // namespace gpmpc::examples::online
