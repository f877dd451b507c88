// Iterated LPV-MPC, Algorithm 1 of the paper (eq. (23)–(32)).
#include "gpmpc/mpc/lpv_mpc.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "gpmpc/mpc/plan.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"

namespace gpmpc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double steady_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

const LpvSettings& checked(const LpvSettings& settings) {
  if (settings.max_iterations < 1)
    throw std::invalid_argument("LPV-MPC: max_iterations (nloop) must be >= 1");
  if (settings.cold_start_iterations < 0)
    throw std::invalid_argument("LPV-MPC: cold_start_iterations must be >= 0");
  if (settings.acceleration_iterations < 0)
    throw std::invalid_argument("LPV-MPC: acceleration_iterations (nacc) must be >= 0");
  if (!(settings.scheduling_tolerance > 0))
    throw std::invalid_argument("LPV-MPC: scheduling_tolerance (eps_p) must be > 0");
  if (settings.line_search_trials < 0)
    throw std::invalid_argument("LPV-MPC: line_search_trials must be >= 0");
  if (!(settings.constraint_penalty >= 0) || !std::isfinite(settings.constraint_penalty))
    throw std::invalid_argument("LPV-MPC: constraint_penalty must be finite and >= 0");
  if (!(settings.time_budget_s > 0))
    throw std::invalid_argument("LPV-MPC: time_budget_s must be > 0 (infinity: no budget)");
  return settings;
}

// Whether f's Jacobian [∂f/∂x ∂f/∂u] is the same at a few probe points spread over a few
// orders of magnitude (f affine). A non-finite Jacobian counts as "not affine".
bool nominal_is_affine(const NominalDynamics& f) {
  const Index nx = f.state_dim(), nu = f.input_dim();
  NominalLinearizationTpl<double> linearization(f);
  VectorXd x(nx), u(nu), value(nx);
  MatrixXd reference(nx, nx + nu), jacobian(nx, nx + nu);
  constexpr double kScales[] = {0.0, 0.3, 1.0, 7.0};
  for (int p = 0; p < 4; ++p) {
    for (Index k = 0; k < nx + nu; ++k) {
      const double v = kScales[p] * std::sin(1.0 + 2.7 * double(p) + 1.3 * double(k));
      (k < nx ? x[k] : u[k - nx]) = v;
    }
    linearization.linearize(x, u, value, p == 0 ? reference : jacobian);
    if (!(p == 0 ? reference : jacobian).allFinite()) return false;
    if (p > 0 && (jacobian - reference).cwiseAbs().maxCoeff() >
                     1e-12 * std::max(1.0, reference.cwiseAbs().maxCoeff()))
      return false;
  }
  return true;
}

}  // namespace

bool scheduling_changes_dynamics(const MpcProblem& problem, const LpvSettings& settings) {
  const GpSystem& sys = problem.system();
  const bool gp_gradient_in_a =
      settings.method == MomentMethod::taylor ||
      (settings.method == MomentMethod::exact && settings.em_mean_gradient);
  if (sys.has_gp() && gp_gradient_in_a) return true;
  return !nominal_is_affine(sys.nominal());
}

std::unique_ptr<qp::StageQpSolver> default_qp_solver(const MpcProblem& problem,
                                                     const LpvSettings& settings) {
  // Rate rows couple stages: the Riccati recursion does not take them, condensing does.
  if (problem.has_input_rate_limits()) return std::make_unique<qp::CondensingSolver>();
  if (scheduling_changes_dynamics(problem, settings)) return std::make_unique<qp::RiccatiSolver>();
  return std::make_unique<qp::CondensingSolver>();
}

LpvMpc::LpvMpc(const MpcProblem& problem, LpvSettings settings,
               std::unique_ptr<qp::StageQpSolver> solver)
    : problem_(&problem),
      settings_(checked(settings)),
      solver_(solver ? std::move(solver) : default_qp_solver(problem, settings_)),
      propagator_(problem.system(), problem.horizon()),
      scheduler_(propagator_, settings_.method),
      qp_builder_(problem, settings_.method, settings_.em_mean_gradient),
      merit_(problem, settings_.constraint_penalty),
      input_limiter_(problem),
      line_search_(settings_.line_search_trials, settings_.scheduling_tolerance,
                   MatrixXd::Zero(problem.system().input_dim(), problem.horizon())),
      scheduling_(make_scheduling(propagator_)),
      previous_scheduling_(make_scheduling(propagator_)),
      simulation_(propagator_.make_trajectory()),
      qp_(qp_builder_.make_qp()),
      plan_(MatrixXd::Zero(problem.system().input_dim(), problem.horizon())),
      best_plan_(plan_),
      qp_plan_(plan_),
      x0_(VectorXd::Zero(problem.system().state_dim())) {
  // The solver solves the problem's QP: its rate limits, or none (a MultipleShootingSolver
  // built with limits for another problem gets them replaced).
  if (!input_limiter_.attach(*solver_))
    throw std::invalid_argument(
        "LPV-MPC: the QP solver does not take the problem's input-rate limits (the Riccati "
        "solver solves rows within one stage only; qp::CondensingSolver and "
        "qp::MultipleShootingSolver take them)");
  const auto iterations =
      std::size_t(std::max(settings_.max_iterations, settings_.cold_start_iterations));
  result_.scheduling_difference.reserve(iterations);
  result_.accelerated.reserve(iterations);
  result_.step_length.reserve(iterations);
  result_.plan = plan_;
  result_.input.setZero(problem.system().input_dim());
  result_.chance_level_capped.assign(std::size_t(problem.horizon() + 1), false);
}

void LpvMpc::set_previous_input(const Eigen::Ref<const VectorXd>& input) {
  input_limiter_.set_previous_input(input);
}

void LpvMpc::set_plan(const Eigen::Ref<const MatrixXd>& plan) {
  if (plan.rows() != plan_.rows() || plan.cols() != plan_.cols())
    throw std::invalid_argument("LPV-MPC: the plan must be " + std::to_string(plan_.rows()) +
                                " x " + std::to_string(plan_.cols()));
  if (!plan.allFinite()) throw std::invalid_argument("LPV-MPC: the plan is not finite");
  plan_ = plan;
  carried_plan_ = CarriedPlan::as_set;
}

double LpvMpc::now() const { return settings_.clock ? settings_.clock() : steady_seconds(); }

bool LpvMpc::simulate_plan() {
  return propagator_.propagate(settings_.method, x0_, plan_, simulation_) ==
         PropagationStatus::success;
}

double LpvMpc::simulation_merit(const Eigen::Ref<const MatrixXd>& reference) {
  return merit_(simulation_, reference, input_limiter_);
}

LpvQpBuild LpvMpc::build_qp(const Eigen::Ref<const MatrixXd>& reference, QpDynamics dynamics) {
  const LpvQpBuild build = qp_builder_.build(scheduling_, x0_, reference, qp_, dynamics);
  result_.chance_level_capped = qp_builder_.chance_level_capped();
  return build;
}

qp::Status LpvMpc::solve_qp(const LpvQpBuild& build, bool warm) {
  // A QP the solver cannot take (its Hessian not positive definite: model values far outside
  // their scale) comes back as the solve's status (not_convex, invalid_data); the next update
  // replaces its data.
  if (!solver_set_up_) {
    solver_->setup(qp_, settings_.qp);
    solver_set_up_ = true;
  } else {
    solver_->update(qp_, build.dynamics_changed ? qp::Change::all : qp::Change::vectors);
  }
  return warm ? solver_->solve(solver_->solution().active) : solver_->solve();
}

void LpvMpc::reset_result() {
  LpvResult& r = result_;
  r.iterations = 0;
  r.scheduling_difference.clear();
  r.accelerated.clear();
  r.step_length.clear();
  r.merit = kInf;
  r.qp_time_s = r.simulation_time_s = 0;
  r.qp_status = qp::Status::not_set_up;
  r.max_slack = 0;
  r.nominal_start = false;
  r.inaccurate_stages = 0;
}

// An invalid measurement or reference: apply the shifted plan, clipped (finite, in the box).
// The plan is one step older at the next step, which shifts it again.
const LpvResult& LpvMpc::hold_shifted_plan(double start) {
  LpvResult& r = result_;
  r.status = LpvStatus::invalid_input;
  if (carried_plan_ == CarriedPlan::applied) shift_plan(plan_);
  if (carried_plan_ == CarriedPlan::as_set) carried_plan_ = CarriedPlan::applied;
  r.plan = plan_;
  input_limiter_.clip(r.plan);
  r.input = r.plan.col(0);
  input_limiter_.limit(r.input);
  r.total_time_s = (now() - start);
  return r;
}

LpvMpc::Iterate LpvMpc::initial_scheduling(const Eigen::Ref<const MatrixXd>& reference) {
  const double t = now();
  // The shifted plan (30), re-simulated; (28) at the first step or if that simulation fails.
  bool simulated = false;
  if (carried_plan_ != CarriedPlan::none) {
    if (carried_plan_ == CarriedPlan::applied) shift_plan(plan_);
    input_limiter_.clip(plan_);
    simulated = simulate_plan();
  }
  if (simulated) {
    scheduler_.on_simulation(simulation_, scheduling_);
  } else {
    plan_.setZero();
    scheduler_.at_rest(x0_, propagator_, scheduling_);
  }
  input_limiter_.clip(plan_);
  best_plan_ = plan_;
  // The merit of the plan the line search starts from. (28) is not a simulation: its plan
  // (zero, clipped) is simulated for its merit only, so that the first QP's step must also beat
  // doing nothing; on a long horizon the first linearisation at rest can otherwise predict a
  // plan whose simulation diverges. The scheduling stays (28).
  Iterate it;
  it.max_iterations = simulated
                          ? settings_.max_iterations
                          : std::max(settings_.max_iterations, settings_.cold_start_iterations);
  it.simulation_is_best = simulated || simulate_plan();
  it.current_merit = it.simulation_is_best ? simulation_merit(reference) : kInf;
  // The scheduling change a full step must stay below to be accepted without a merit
  // decrease. A warm start (the shifted plan, close to the previous step's fixed point)
  // accepts its first full step; the cold start (28) must decrease the merit (−1: no step
  // contracts), and so must the first step from the nominal plan, which is not a fixed point
  // of the iteration.
  it.previous_difference = simulated ? kInf : -1;
  it.rest_scheduling = !simulated;
  it.real_time_iteration = simulated && settings_.max_iterations == 1;
  result_.simulation_time_s += (now() - t);
  if (!simulated && settings_.cold_start == ColdStart::nominal_plan)
    start_from_nominal_plan(reference, it);
  it.best_merit = it.current_merit;
  return it;
}

// ColdStart::nominal_plan: the nominal model's plan at the rest scheduling (28), whose Σx = 0
// leaves the constraints untightened, replaces the zero plan if its simulation's merit is
// lower; the iteration then starts from it as from a warm start, scheduled on its simulation.
void LpvMpc::start_from_nominal_plan(const Eigen::Ref<const MatrixXd>& reference, Iterate& it) {
  double t = now();
  const LpvQpBuild build = build_qp(reference, QpDynamics::nominal_model);
  const qp::Status qs = build.finite ? solve_qp(build, /*warm=*/false) : qp::Status::invalid_data;
  result_.qp_time_s += (now() - t);
  if (qs != qp::Status::optimal) return;  // simulation_ still simulates the zero plan
  t = now();
  const qp::StageSolution& sol = solver_->solution();
  plan_ = Eigen::Map<const MatrixXd>(sol.u.data(), plan_.rows(), plan_.cols());
  input_limiter_.clip(plan_);
  const double nominal_merit = simulate_plan() ? simulation_merit(reference) : kInf;
  if (nominal_merit < it.current_merit) {
    result_.nominal_start = it.simulation_is_best = true;
    it.rest_scheduling = false;
    it.current_merit = nominal_merit;
    best_plan_ = plan_;
    scheduler_.on_simulation(simulation_, scheduling_);
  } else {
    plan_ = best_plan_;  // the zero plan, clipped, whose simulation simulation_ was
    it.simulation_is_best = it.simulation_is_best && simulate_plan();
  }
  result_.simulation_time_s += (now() - t);
}

// (27) at the frozen scheduling; its solution in qp_plan_.
bool LpvMpc::solve_frozen_qp(const Eigen::Ref<const MatrixXd>& reference, Iterate& it) {
  LpvResult& r = result_;
  const double t = now();
  const LpvQpBuild build = build_qp(reference, QpDynamics::gp_model);
  if (!build.finite) {
    r.status = LpvStatus::propagation_failed;
    r.qp_time_s += (now() - t);
    return false;
  }
  // A QP the solver rejects is a failed step.
  r.qp_status = solve_qp(build, it.warm);
  r.qp_time_s += (now() - t);
  ++r.iterations;
  if (r.qp_status != qp::Status::optimal) {
    r.status = LpvStatus::qp_failed;
    return false;
  }
  it.warm = true;
  const qp::StageSolution& sol = solver_->solution();
  r.max_slack = sol.max_slack;
  qp_plan_ = Eigen::Map<const MatrixXd>(sol.u.data(), qp_plan_.rows(), qp_plan_.cols());
  return true;
}

// Simulates (12) with the trial plans of the line search on plan_ → qp_plan_ until one is
// accepted; without one, plan_ is restored.
LpvMpc::LineSearchStep LpvMpc::line_search(const Eigen::Ref<const MatrixXd>& reference,
                                           Iterate& it) {
  line_search_.start(plan_);
  LineSearchStep step;
  for (int k = 0; k < line_search_.trials(); ++k) {
    line_search_.trial_plan(k, qp_plan_, plan_);
    it.simulation_is_best = false;
    if (!simulate_plan()) continue;
    step.simulated_any = true;
    step.merit = simulation_merit(reference);
    step.difference = scheduling_change(scheduling_, simulation_);
    if (line_search_.accepts(k, step.merit, step.difference, it.current_merit,
                             it.previous_difference)) {
      step.alpha = LineSearch::step_length(k);
      return step;
    }
  }
  step.alpha = 0;
  plan_ = line_search_.base();
  return step;
}

// No step length gave an acceptable plan. (28) linearises at rest, not along the start plan's
// trajectory, so its QP step need not descend: schedule on the start plan's simulation once
// and iterate again.
bool LpvMpc::leave_rest_scheduling(const LineSearchStep& step, Iterate& it) {
  if (!step.simulated_any || !it.rest_scheduling || !simulate_plan()) return false;
  it.rest_scheduling = false;
  it.simulation_is_best = true;
  result_.scheduling_difference.push_back(scheduling_change(scheduling_, simulation_));
  result_.accelerated.push_back(false);
  scheduler_.on_simulation(simulation_, scheduling_);
  return true;
}

void LpvMpc::accept_step(const LineSearchStep& step, Iterate& it) {
  it.rest_scheduling = false;
  it.current_merit = step.merit;
  // The change the full step would have made, to first order.
  it.previous_difference = step.difference / step.alpha;
  const bool fixed_point = step.difference < step.alpha * settings_.scheduling_tolerance;
  // The real-time iteration (one QP per step) continues across steps through the shifted plan:
  // keeping a plan of smaller merit instead of its accepted iterate would stop it there.
  const bool real_time_iteration = it.max_iterations == 1;
  if (step.merit < it.best_merit || fixed_point || real_time_iteration) {
    it.best_merit = step.merit;
    best_plan_ = plan_;
    it.simulation_is_best = true;
  }
}

// The real-time iteration's QP step is accepted whole, as the first full step of a warm start
// always is (it contracts), so simulating its plan here would only repeat the next step's work:
// that step simulates the shifted plan from the measured state (30). The applied plan is the
// QP's; simulation_ stays the simulation of the plan the QP was built on.
void LpvMpc::apply_qp_plan_unsimulated() {
  best_plan_ = qp_plan_;
  result_.step_length.push_back(1);
}

// (29)–(32): the next scheduling from the accepted simulation, or from the QP's prediction
// while that is far from the simulation (the acceleration (31)). Returns the scheduling change.
double LpvMpc::update_scheduling(const LineSearchStep& step, int iteration) {
  const Index np = problem_->horizon();
  const qp::StageSolution& sol = solver_->solution();
  double prediction_gap = 0;  // max_i ‖μx(i) − μ̂x(i)‖², (32)
  for (Index i = 0; i <= np; ++i)
    prediction_gap = std::max(
        prediction_gap, (simulation_.state_mean[std::size_t(i)] - sol.x.col(i)).squaredNorm());
  const bool accelerate = step.alpha == 1 && iteration <= settings_.acceleration_iterations &&
                          prediction_gap >= settings_.acceleration_tolerance;
  double difference = step.difference;
  if (accelerate) {
    previous_scheduling_.assign_point(scheduling_);
    scheduler_.on_prediction(sol.x, simulation_, propagator_, scheduling_);
    difference = scheduling_change(previous_scheduling_, scheduling_);
  } else {
    scheduler_.on_simulation(simulation_, scheduling_);
  }
  result_.scheduling_difference.push_back(difference);
  result_.accelerated.push_back(accelerate);
  return difference;
}

// The plan of smallest merit is applied; its prediction is re-simulated if the last
// simulation was another plan's.
const LpvResult& LpvMpc::finish_step(const Eigen::Ref<const MatrixXd>& reference, const Iterate& it,
                                     double start) {
  LpvResult& r = result_;
  plan_ = best_plan_;
  r.merit = it.best_merit;
  if (!it.simulation_is_best && !it.real_time_iteration) {
    const double t = now();
    if (simulate_plan()) r.merit = simulation_merit(reference);
    r.simulation_time_s += (now() - t);
  }
  carried_plan_ = CarriedPlan::applied;
  r.plan = best_plan_;
  r.input = r.plan.col(0);
  input_limiter_.limit(r.input);
  r.inaccurate_stages = simulation_.inaccurate_stages;
  r.total_time_s = (now() - start);
  return r;
}

// Algorithm 1: from the initial scheduling, solve the QP at the frozen scheduling, take a step
// along its input update, re-simulate and reschedule, until the scheduling stops changing.
const LpvResult& LpvMpc::step(const Eigen::Ref<const VectorXd>& state,
                              const Eigen::Ref<const MatrixXd>& reference) {
  const double start = now();
  const GpSystem& sys = problem_->system();
  reset_result();
  const bool valid = state.size() == sys.state_dim() && state.allFinite() &&
                     reference.rows() == sys.output_dim() &&
                     reference.cols() == problem_->horizon() && reference.allFinite();
  if (!valid) return hold_shifted_plan(start);
  x0_ = state;
  input_limiter_.update(*solver_);

  Iterate it = initial_scheduling(reference);
  result_.status = LpvStatus::not_converged;
  double iteration_start = start;
  for (int l = 1; l <= it.max_iterations; ++l) {
    // The budget: the next iteration is taken to last as long as the last one did.
    const double t_now = now();
    if (l > 1 && (t_now - start) + (t_now - iteration_start) > settings_.time_budget_s) {
      result_.status = LpvStatus::deadline;
      break;
    }
    iteration_start = t_now;
    if (!solve_frozen_qp(reference, it)) break;
    if (it.real_time_iteration) {
      apply_qp_plan_unsimulated();
      break;
    }
    const double t = now();
    const LineSearchStep step = line_search(reference, it);
    if (step.alpha == 0) {
      result_.step_length.push_back(0);
      const bool retry = leave_rest_scheduling(step, it);
      result_.simulation_time_s += (now() - t);
      if (retry) continue;
      if (!step.simulated_any) result_.status = LpvStatus::propagation_failed;
      break;
    }
    result_.step_length.push_back(step.alpha);
    accept_step(step, it);
    const double difference = update_scheduling(step, l);
    result_.simulation_time_s += (now() - t);
    if (difference < step.alpha * settings_.scheduling_tolerance) {
      result_.status = LpvStatus::converged;
      break;
    }
  }
  return finish_step(reference, it, start);
}

}  // namespace gpmpc
