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

// The constraint rows of one chance constraint, split into box rows (one variable) and general
// rows, with their tightened bounds at a covariance (21).
struct RowSplit {
  std::vector<Index> box, general;
  void split(const ChanceConstraint* c) {
    box.clear();
    general.clear();
    if (!c) return;
    for (Index j = 0; j < c->rows(); ++j)
      (c->polytope().axis_of_row(j) >= 0 ? box : general).push_back(j);
  }
};

void check_settings(const LpvSettings& settings) {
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
}

// Tightens one side of a box [lower, upper] by the row a·v ≤ t on one variable v.
void tighten_box_side(double a, double t, double& lower, double& upper) {
  if (a > 0)
    upper = std::min(upper, t / a);
  else
    lower = std::max(lower, t / a);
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
      settings_(std::move(settings)),
      solver_(solver ? std::move(solver) : default_qp_solver(problem, settings_)),
      propagator_(problem.system(), problem.horizon()) {
  check_settings(settings_);
  size_workspace();
  split_constraint_rows();
  set_up_qp_structure();
  set_up_rate_limits();
}

// The solver solves the problem's QP: its rate limits, or none (a MultipleShootingSolver built
// with limits for another problem gets them replaced). The first move is free until an input
// has been applied; its rows stay, so the QP's structure never changes.
void LpvMpc::set_up_rate_limits() {
  if (problem_->has_input_rate_limits()) {
    rates_.delta = problem_->input_rate_limits();
    rates_.u_previous.setZero(problem_->system().input_dim());
    rates_.first_move_free = true;
  }
  if (!solver_->set_rate_limits(rates_))
    throw std::invalid_argument(
        "LPV-MPC: the QP solver does not take the problem's input-rate limits (the Riccati "
        "solver solves rows within one stage only; qp::CondensingSolver and "
        "qp::MultipleShootingSolver take them)");
}

void LpvMpc::set_previous_input(const Eigen::Ref<const VectorXd>& input) {
  const Index nu = problem_->system().input_dim();
  if (input.size() != nu)
    throw std::invalid_argument("LPV-MPC: the previous input must have size nu = " +
                                std::to_string(nu));
  if (!input.allFinite()) throw std::invalid_argument("LPV-MPC: the previous input is not finite");
  if (rates_.u_previous.size() != 0) rates_.u_previous = input;
  has_previous_input_ = true;
}

// u(k−1) of this step for the first move's rows. Does not allocate.
void LpvMpc::update_rate_limits() {
  if (rates_.delta.size() == 0) return;
  rates_.first_move_free = !has_previous_input_;
  solver_->set_rate_limits(rates_);  // the rows of setup(): always taken
}

// Σ_i Σ_c max(0, |μu(i)[c] − μu(i−1)[c]| − δ[c]), with μu(−1) = u(k−1) when it is known.
double LpvMpc::rate_violation() const {
  if (rates_.delta.size() == 0) return 0;
  const Index np = problem_->horizon();
  double violation = 0;
  for (Index i = has_previous_input_ ? 0 : 1; i < np; ++i) {
    const VectorXd& u = trajectory_.input_mean[std::size_t(i)];
    const VectorXd& before =
        i == 0 ? rates_.u_previous : trajectory_.input_mean[std::size_t(i - 1)];
    for (Index c = 0; c < u.size(); ++c)
      violation += std::max(0.0, std::abs(u[c] - before[c]) - rates_.delta[c]);
  }
  return violation;
}

void LpvMpc::limit_applied_input(VectorXd& input) {
  if (rates_.delta.size() != 0 && has_previous_input_) {
    input = input.cwiseMax(rates_.u_previous - rates_.delta);
    input = input.cwiseMin(rates_.u_previous + rates_.delta);
  }
  clip_to_box(input, input_box_lower_, input_box_upper_);
  if (rates_.u_previous.size() != 0) rates_.u_previous = input;
  has_previous_input_ = true;
}

void LpvMpc::size_workspace() {
  const GpSystem& sys = problem_->system();
  const Index nx = sys.state_dim(), nu = sys.input_dim(), np = problem_->horizon();
  const MatrixXd& c = sys.output_matrix();
  trajectory_ = propagator_.make_trajectory();
  p_mean_.assign(std::size_t(np + 1), VectorXd::Zero(nx));
  p_mean_old_ = p_mean_;
  p_cov_.assign(std::size_t(np + 1), MatrixXd::Zero(nx, nx));
  p_cov_old_ = p_cov_;
  p_input_old_.assign(std::size_t(np), VectorXd::Zero(nu));
  p_stage_.assign(std::size_t(np), propagator_.make_stage());
  plan_.setZero(nu, np);
  best_plan_.setZero(nu, np);
  base_plan_.setZero(nu, np);
  qp_plan_.setZero(nu, np);
  x0_.setZero(nx);
  scratch_mean_.setZero(nx);
  scratch_cov_.setZero(nx, nx);
  a_full_.setZero(nx, nx + nu);
  k_sigma_.setZero(nu, nx);
  input_cov_.setZero(nu, nu);
  output_weight_ = c.transpose() * problem_->state_weight() * c;
  input_weight_ = sys.feedback_gain().transpose() * problem_->input_weight() * sys.feedback_gain();
  output_error_.setZero(c.rows());
  weighted_error_.setZero(c.rows());
  weighted_input_.setZero(nu);
  if (sys.has_gp()) gp_jacobian_.setZero(sys.gp_output_dim(), nx + nu);
  const auto iterations =
      std::size_t(std::max(settings_.max_iterations, settings_.cold_start_iterations));
  result_.scheduling_difference.reserve(iterations);
  result_.accelerated.reserve(iterations);
  result_.step_length.reserve(iterations);
  result_.plan.setZero(nu, np);
  result_.input.setZero(nu);
  result_.chance_level_capped.assign(std::size_t(np + 1), false);
}

// Box rows (one variable) become bounds, the other rows general D/E rows of the QP. The input
// box implied by axis-aligned input rows bounds every applied input.
void LpvMpc::split_constraint_rows() {
  const Index nu = problem_->system().input_dim();
  const ChanceConstraint* in = input_constraints();
  const ChanceConstraint* st = state_constraints();
  if (in) {
    in->polytope().implied_box(input_box_lower_, input_box_upper_);
  } else {
    input_box_lower_ = VectorXd::Constant(nu, -kInf);
    input_box_upper_ = VectorXd::Constant(nu, kInf);
  }
  RowSplit rows;
  rows.split(in);
  input_rows_general_ = rows.general;
  rows.split(st);
  state_rows_general_ = rows.general;
  // Soft state rows are all polytopic rows (the stage QP softens those only), at stages 1..Np.
  if (st && problem_->state_penalty()) {
    state_rows_general_.clear();
    for (Index j = 0; j < st->rows(); ++j) state_rows_general_.push_back(j);
  }
}

// The QP's fixed structure: cost (25) as ½xᵀ(2CᵀQC)x − (2CᵀQr)ᵀx and ½uᵀ(2R)u; general rows
// as D/E rows (with their soft weights), box rows as bounds.
void LpvMpc::set_up_qp_structure() {
  const GpSystem& sys = problem_->system();
  const Index nx = sys.state_dim(), nu = sys.input_dim(), np = problem_->horizon();
  const ChanceConstraint* in = input_constraints();
  const ChanceConstraint* st = state_constraints();
  const std::optional<SoftPenalty>& penalty = problem_->state_penalty();
  qp_ = qp::StageQp::sized(nx, nu, np);
  const MatrixXd& c = sys.output_matrix();
  const MatrixXd cqc = 2.0 * c.transpose() * problem_->state_weight() * c;
  cost_gain_ = -2.0 * c.transpose() * problem_->state_weight();
  const Index n_in = Index(input_rows_general_.size()), n_st = Index(state_rows_general_.size());
  for (Index i = 0; i < np; ++i) {
    qp::Stage& s = qp_.stages[std::size_t(i)];
    s.R = 2.0 * problem_->input_weight();
    if (i > 0) s.Q = cqc;
    const Index nst = i > 0 ? n_st : 0;
    s.D.setZero(n_in + nst, nx);
    s.E.setZero(n_in + nst, nu);
    s.lower = VectorXd::Constant(n_in + nst, -kInf);
    s.upper = VectorXd::Constant(n_in + nst, kInf);
    for (Index r = 0; r < n_in; ++r)
      s.E.row(r) = in->polytope().normals.row(input_rows_general_[std::size_t(r)]);
    for (Index r = 0; r < nst; ++r)
      s.D.row(n_in + r) = st->polytope().normals.row(state_rows_general_[std::size_t(r)]);
    if (penalty && nst > 0) {
      s.soft_linear.setZero(n_in + nst);
      s.soft_quadratic.setZero(n_in + nst);
      s.soft_linear.tail(nst) = penalty->linear;
      s.soft_quadratic.tail(nst) = penalty->quadratic;
    }
  }
  qp_.terminal.Q = cqc;
  qp_.terminal.D.setZero(n_st, nx);
  qp_.terminal.lower = VectorXd::Constant(n_st, -kInf);
  qp_.terminal.upper = VectorXd::Constant(n_st, kInf);
  for (Index r = 0; r < n_st; ++r)
    qp_.terminal.D.row(r) = st->polytope().normals.row(state_rows_general_[std::size_t(r)]);
  if (penalty && n_st > 0) {
    qp_.terminal.soft_linear = penalty->linear;
    qp_.terminal.soft_quadratic = penalty->quadratic;
  }
}

const ChanceConstraint* LpvMpc::input_constraints() const {
  return problem_->input_constraints() ? &*problem_->input_constraints() : nullptr;
}

const ChanceConstraint* LpvMpc::state_constraints() const {
  return problem_->state_constraints() ? &*problem_->state_constraints() : nullptr;
}

void LpvMpc::set_plan(const Eigen::Ref<const MatrixXd>& plan) {
  if (plan.rows() != plan_.rows() || plan.cols() != plan_.cols())
    throw std::invalid_argument("LPV-MPC: the plan must be " + std::to_string(plan_.rows()) +
                                " x " + std::to_string(plan_.cols()));
  if (!plan.allFinite()) throw std::invalid_argument("LPV-MPC: the plan is not finite");
  plan_ = plan;
  has_plan_ = true;
  shift_next_ = false;
}

// Stage data (moments, linearisation) at p(i), for a scheduling not produced by simulation.
void LpvMpc::schedule_stage(Index i) {
  const auto si = std::size_t(i);
  VectorXd& input = trajectory_.input_mean[si];  // μu(i) of the scheduling = the plan's
  propagator_.step(settings_.method, p_mean_[si], p_cov_[si], input, p_stage_[si], scratch_mean_,
                   scratch_cov_);
}

double LpvMpc::scheduling_difference() const {
  double d = 0;
  for (std::size_t i = 0; i < p_input_old_.size(); ++i) {
    d = std::max(d, (p_mean_[i] - p_mean_old_[i]).cwiseAbs().maxCoeff());
    d = std::max(d, (trajectory_.input_mean[i] - p_input_old_[i]).cwiseAbs().maxCoeff());
    d = std::max(d, (p_cov_[i] - p_cov_old_[i]).cwiseAbs().maxCoeff());
  }
  return d;
}

double LpvMpc::simulation_difference() const {
  double d = 0;
  for (std::size_t i = 0; i < p_input_old_.size(); ++i) {
    d = std::max(d, (trajectory_.state_mean[i] - p_mean_[i]).cwiseAbs().maxCoeff());
    d = std::max(d, (trajectory_.input_mean[i] - p_input_old_[i]).cwiseAbs().maxCoeff());
    d = std::max(d, (trajectory_.state_cov[i] - p_cov_[i]).cwiseAbs().maxCoeff());
  }
  return d;
}

double LpvMpc::merit(const Eigen::Ref<const MatrixXd>& reference) {
  double m = tracking_cost(reference);
  if (settings_.constraint_penalty > 0) m += settings_.constraint_penalty * constraint_violation();
  return std::isfinite(m) ? m : kInf;
}

// (20) of trajectory_: E‖r − Cx‖²_Q + E‖u‖²_R with u = μu + K(x − μx).
double LpvMpc::tracking_cost(const Eigen::Ref<const MatrixXd>& reference) {
  const Index np = problem_->horizon();
  const MatrixXd& c = problem_->system().output_matrix();
  const bool traces = problem_->variance_cost();
  double cost = 0;
  for (Index i = 1; i <= np; ++i) {
    const auto si = std::size_t(i);
    output_error_ = reference.col(i - 1);
    output_error_.noalias() -= c * trajectory_.state_mean[si];
    weighted_error_.noalias() = problem_->state_weight() * output_error_;
    cost += output_error_.dot(weighted_error_);
    if (traces) cost += output_weight_.cwiseProduct(trajectory_.state_cov[si]).sum();
  }
  for (Index i = 0; i < np; ++i) {
    const auto si = std::size_t(i);
    weighted_input_.noalias() = problem_->input_weight() * trajectory_.input_mean[si];
    cost += trajectory_.input_mean[si].dot(weighted_input_);
    if (traces) cost += input_weight_.cwiseProduct(trajectory_.state_cov[si]).sum();
  }
  return cost;
}

// The ℓ1 violation of the tightened constraints (21) by trajectory_.
double LpvMpc::constraint_violation() {
  const Index np = problem_->horizon();
  const MatrixXd& k = problem_->system().feedback_gain();
  double violation = 0;
  if (const ChanceConstraint* st = state_constraints())
    for (Index i = 1; i <= np; ++i) {
      const auto si = std::size_t(i);
      for (Index j = 0; j < st->rows(); ++j)
        violation += std::max(0.0, st->polytope().normals.row(j).dot(trajectory_.state_mean[si]) -
                                       st->tightened_bound(j, trajectory_.state_cov[si]));
    }
  if (const ChanceConstraint* in = input_constraints())
    for (Index i = 0; i < np; ++i) {
      const auto si = std::size_t(i);
      k_sigma_.noalias() = k * trajectory_.state_cov[si];
      input_cov_.noalias() = k_sigma_ * k.transpose();  // K Σx Kᵀ
      for (Index j = 0; j < in->rows(); ++j)
        violation += std::max(0.0, in->polytope().normals.row(j).dot(trajectory_.input_mean[si]) -
                                       in->tightened_bound(j, input_cov_));
    }
  return violation + rate_violation();
}

bool LpvMpc::propagate_plan() {
  return propagator_.propagate(settings_.method, x0_, plan_, trajectory_) ==
         PropagationStatus::success;
}

// (23) + (25) + (26) at the current scheduling.
bool LpvMpc::build_qp(const Eigen::Ref<const MatrixXd>& reference, bool nominal_only) {
  qp_.x0 = x0_;
  linearize_dynamics(nominal_only);
  set_tracking_cost(reference);
  tighten_constraints();
  return qp_is_finite();
}

// (23): A(p), B(p) and the affine term c(p) of every stage, linearised at the scheduling.
void LpvMpc::linearize_dynamics(bool nominal_only) {
  const GpSystem& sys = problem_->system();
  const Index nx = sys.state_dim(), nu = sys.input_dim(), np = problem_->horizon();
  // ∂μGP/∂w (Taylor, (13)) or ∂μEM/∂w (EM with em_mean_gradient) joins A; both are Gᵀ S.
  const bool gp_term = sys.has_gp() && !nominal_only;
  const bool gp_gradient =
      gp_term && (settings_.method == MomentMethod::taylor ||
                  (settings_.method == MomentMethod::exact && settings_.em_mean_gradient));
  matrices_changed_ = false;
  for (Index i = 0; i < np; ++i) {
    const auto si = std::size_t(i);
    const StageLinearization& st = p_stage_[si];
    qp::Stage& s = qp_.stages[si];
    if (gp_gradient)
      mean_dynamics_jacobian(sys, st, gp_jacobian_, a_full_);
    else
      a_full_ = st.jacobian;
    if (s.A != a_full_.leftCols(nx) || s.B != a_full_.rightCols(nu)) matrices_changed_ = true;
    s.A = a_full_.leftCols(nx);
    s.B = a_full_.rightCols(nu);
    s.c = st.nominal;
    if (gp_term) s.c.noalias() += sys.gp_output_matrix() * st.gp.mean;
    s.c.noalias() -= s.A * p_mean_[si];
    s.c.noalias() -= s.B * trajectory_.input_mean[si];
  }
}

// (25): the linear term −2CᵀQr of the tracking cost; its Hessian is fixed at construction.
void LpvMpc::set_tracking_cost(const Eigen::Ref<const MatrixXd>& reference) {
  const Index np = problem_->horizon();
  for (Index i = 1; i < np; ++i)
    qp_.stages[std::size_t(i)].q.noalias() = cost_gain_ * reference.col(i - 1);
  qp_.terminal.q.noalias() = cost_gain_ * reference.col(np - 1);
}

// (26): the chance constraints tightened with Σx of the scheduling; records where a back-off
// was capped.
void LpvMpc::tighten_constraints() {
  const Index np = problem_->horizon();
  for (Index i = 0; i <= np; ++i) {
    const bool input_capped = i < np && tighten_input_constraints(i);
    const bool state_capped = i > 0 && tighten_state_constraints(i);
    result_.chance_level_capped[std::size_t(i)] = input_capped || state_capped;
  }
}

bool LpvMpc::tighten_input_constraints(Index i) {
  const ChanceConstraint* in = input_constraints();
  if (!in) return false;
  const MatrixXd& k = problem_->system().feedback_gain();
  qp::Stage& s = qp_.stages[std::size_t(i)];
  k_sigma_.noalias() = k * p_cov_[std::size_t(i)];
  input_cov_.noalias() = k_sigma_ * k.transpose();  // K Σx Kᵀ
  const auto& poly = in->polytope();
  bool capped = false, row_capped = false;
  s.u_lower.setConstant(-kInf);
  s.u_upper.setConstant(kInf);
  for (Index j = 0; j < poly.rows(); ++j) {
    const double t = in->tightened_bound(j, input_cov_, &row_capped);
    capped = capped || row_capped;
    const Index axis = poly.axis_of_row(j);
    if (axis >= 0) tighten_box_side(poly.normals(j, axis), t, s.u_lower[axis], s.u_upper[axis]);
  }
  for (std::size_t r = 0; r < input_rows_general_.size(); ++r) {
    s.upper[Index(r)] = in->tightened_bound(input_rows_general_[r], input_cov_, &row_capped);
    capped = capped || row_capped;
  }
  return capped;
}

bool LpvMpc::tighten_state_constraints(Index i) {
  const ChanceConstraint* stc = state_constraints();
  if (!stc) return false;
  const Index np = problem_->horizon();
  const MatrixXd& sigma = p_cov_[std::size_t(i)];
  const auto& poly = stc->polytope();
  const bool terminal = i == np;
  VectorXd& xl = terminal ? qp_.terminal.x_lower : qp_.stages[std::size_t(i)].x_lower;
  VectorXd& xu = terminal ? qp_.terminal.x_upper : qp_.stages[std::size_t(i)].x_upper;
  bool capped = false, row_capped = false;
  xl.setConstant(-kInf);
  xu.setConstant(kInf);
  // Soft rows are all general rows (the stage QP softens those only): no state box then.
  for (Index j = 0; j < poly.rows() && !problem_->state_penalty(); ++j) {
    const Index axis = poly.axis_of_row(j);
    if (axis < 0) continue;
    const double t = stc->tightened_bound(j, sigma, &row_capped);
    capped = capped || row_capped;
    tighten_box_side(poly.normals(j, axis), t, xl[axis], xu[axis]);
  }
  VectorXd& upper = terminal ? qp_.terminal.upper : qp_.stages[std::size_t(i)].upper;
  const Index offset = terminal ? 0 : Index(input_rows_general_.size());
  for (std::size_t r = 0; r < state_rows_general_.size(); ++r) {
    upper[offset + Index(r)] = stc->tightened_bound(state_rows_general_[r], sigma, &row_capped);
    capped = capped || row_capped;
  }
  return capped;
}

// A scheduling far outside the model's scale (e.g. a finite but absurd measured state) can
// overflow the linearisation: such a QP is not handed to the solver (which would reject it).
bool LpvMpc::qp_is_finite() const {
  for (const qp::Stage& s : qp_.stages)
    if (!s.A.allFinite() || !s.B.allFinite() || !s.c.allFinite() || !s.q.allFinite()) return false;
  return qp_.terminal.q.allFinite();
}

qp::Status LpvMpc::solve_qp(bool warm) {
  // A QP the solver cannot take (its Hessian not positive definite: model values far outside
  // their scale) comes back as the solve's status (not_convex, invalid_data); the next update
  // replaces its data.
  if (!qp_ready_) {
    solver_->setup(qp_, settings_.qp);
    qp_ready_ = true;
  } else {
    solver_->update(qp_, matrices_changed_ ? qp::Change::all : qp::Change::vectors);
  }
  return warm ? solver_->solve(solver_->solution().active) : solver_->solve();
}

void LpvMpc::schedule_on_simulation() {
  const Index np = problem_->horizon();
  for (Index i = 0; i <= np; ++i) {
    p_mean_[std::size_t(i)] = trajectory_.state_mean[std::size_t(i)];
    p_cov_[std::size_t(i)] = trajectory_.state_cov[std::size_t(i)];
  }
  for (Index i = 0; i < np; ++i) p_stage_[std::size_t(i)] = trajectory_.stage[std::size_t(i)];
}

// (28): the state at rest, Σx = 0, the zero plan.
void LpvMpc::schedule_at_rest() {
  const Index np = problem_->horizon();
  plan_.setZero();
  for (Index i = 0; i <= np; ++i) {
    p_mean_[std::size_t(i)] = x0_;
    p_cov_[std::size_t(i)].setZero();
  }
  for (Index i = 0; i < np; ++i) {
    trajectory_.input_mean[std::size_t(i)].setZero();
    schedule_stage(i);
  }
}

double LpvMpc::now() const { return settings_.clock ? settings_.clock() : steady_seconds(); }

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
const LpvResult& LpvMpc::hold_shifted_plan(double start) {
  LpvResult& r = result_;
  r.status = LpvStatus::invalid_input;
  if (has_plan_ && shift_next_) shift_plan(plan_);
  shift_next_ = has_plan_;
  r.plan = plan_;
  clip_to_box(r.plan, input_box_lower_, input_box_upper_);
  r.input = r.plan.col(0);
  limit_applied_input(r.input);
  r.total_time_s = (now() - start);
  return r;
}

LpvMpc::Iterate LpvMpc::initial_scheduling(const Eigen::Ref<const MatrixXd>& reference) {
  const double t = now();
  // The shifted plan (30), re-simulated; (28) at the first step or if that simulation fails.
  bool simulated = false;
  if (has_plan_) {
    if (shift_next_) shift_plan(plan_);
    clip_to_box(plan_, input_box_lower_, input_box_upper_);
    simulated = propagate_plan();
  }
  if (simulated)
    schedule_on_simulation();
  else
    schedule_at_rest();
  clip_to_box(plan_, input_box_lower_, input_box_upper_);
  best_plan_ = plan_;
  // The merit of the plan the line search starts from. (28) is not a simulation: its plan
  // (zero, clipped) is simulated for its merit only, so that the first QP's step must also beat
  // doing nothing; on a long horizon the first linearisation at rest can otherwise predict a
  // plan whose simulation diverges. The scheduling stays (28).
  Iterate it;
  it.max_iterations = simulated
                          ? settings_.max_iterations
                          : std::max(settings_.max_iterations, settings_.cold_start_iterations);
  it.trajectory_is_best = simulated || propagate_plan();
  it.current_merit = it.trajectory_is_best ? merit(reference) : kInf;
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
  const bool built = build_qp(reference, /*nominal_only=*/true);
  const qp::Status qs = built ? solve_qp(/*warm=*/false) : qp::Status::invalid_data;
  result_.qp_time_s += (now() - t);
  if (qs != qp::Status::optimal) return;  // trajectory_ still simulates the zero plan
  t = now();
  const qp::StageSolution& sol = solver_->solution();
  plan_ = Eigen::Map<const MatrixXd>(sol.u.data(), plan_.rows(), plan_.cols());
  clip_to_box(plan_, input_box_lower_, input_box_upper_);
  const double nominal_merit = propagate_plan() ? merit(reference) : kInf;
  if (nominal_merit < it.current_merit) {
    result_.nominal_start = it.trajectory_is_best = true;
    it.rest_scheduling = false;
    it.current_merit = nominal_merit;
    best_plan_ = plan_;
    schedule_on_simulation();
  } else {
    plan_ = best_plan_;  // the zero plan, clipped, whose simulation trajectory_ was
    it.trajectory_is_best = it.trajectory_is_best && propagate_plan();
  }
  result_.simulation_time_s += (now() - t);
}

// (27) at the frozen scheduling; its solution in qp_plan_.
bool LpvMpc::solve_frozen_qp(const Eigen::Ref<const MatrixXd>& reference, Iterate& it) {
  LpvResult& r = result_;
  const double t = now();
  if (!build_qp(reference)) {
    r.status = LpvStatus::propagation_failed;
    r.qp_time_s += (now() - t);
    return false;
  }
  // A QP the solver rejects is a failed step.
  r.qp_status = solve_qp(it.warm);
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

// Backtracking on the input update: simulate (12) with plan + α (plan_QP − plan), α = 1, ½, …
LpvMpc::LineSearchStep LpvMpc::line_search(const Eigen::Ref<const MatrixXd>& reference,
                                           Iterate& it) {
  const Index np = problem_->horizon();
  for (Index i = 0; i < np; ++i)
    p_input_old_[std::size_t(i)] = trajectory_.input_mean[std::size_t(i)];
  base_plan_ = plan_;
  const int trials = std::max(1, settings_.line_search_trials);
  LineSearchStep step;
  double alpha = 1;
  for (int trial = 0; trial < trials; ++trial) {
    if (trial == 0) {
      plan_ = qp_plan_;
    } else {
      alpha *= 0.5;
      plan_ = base_plan_ + alpha * (qp_plan_ - base_plan_);
    }
    it.trajectory_is_best = false;
    if (!propagate_plan()) continue;
    step.simulated_any = true;
    step.merit = merit(reference);
    step.difference = simulation_difference();
    // A full step is also accepted when the iteration contracts (its scheduling change is
    // below the previous one's): the fixed point of (23)-(27) is not the merit's minimiser
    // (Σx and the GP term in c(p) are frozen), so near it the merit may rise by the gap.
    const bool accepted = settings_.line_search_trials == 0 || step.merit < it.current_merit ||
                          (trial == 0 && (step.difference < settings_.scheduling_tolerance ||
                                          step.difference < it.previous_difference));
    if (accepted) {
      step.alpha = alpha;
      return step;
    }
  }
  step.alpha = 0;
  plan_ = base_plan_;
  return step;
}

// No step length gave an acceptable plan. (28) linearises at rest, not along the start plan's
// trajectory, so its QP step need not descend: schedule on the start plan's simulation once
// and iterate again.
bool LpvMpc::leave_rest_scheduling(const LineSearchStep& step, Iterate& it) {
  if (!step.simulated_any || !it.rest_scheduling || !propagate_plan()) return false;
  it.rest_scheduling = false;
  it.trajectory_is_best = true;
  result_.scheduling_difference.push_back(simulation_difference());
  result_.accelerated.push_back(false);
  schedule_on_simulation();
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
    it.trajectory_is_best = true;
  }
}

// The real-time iteration's QP step is accepted whole, as the first full step of a warm start
// always is (it contracts), so simulating its plan here would only repeat the next step's work:
// that step simulates the shifted plan from the measured state (30). The applied plan is the
// QP's; trajectory_ stays the simulation of the plan the QP was built on.
void LpvMpc::apply_qp_plan_unsimulated() {
  best_plan_ = qp_plan_;
  result_.step_length.push_back(1);
}

// (29)–(32): the next scheduling from the accepted simulation, or from the QP's prediction
// while that is far from the simulation (the acceleration (31)). Returns the scheduling change.
double LpvMpc::update_scheduling(const LineSearchStep& step, int iteration) {
  const Index np = problem_->horizon();
  const qp::StageSolution& sol = solver_->solution();
  for (Index i = 0; i <= np; ++i) {
    p_mean_old_[std::size_t(i)] = p_mean_[std::size_t(i)];
    p_cov_old_[std::size_t(i)] = p_cov_[std::size_t(i)];
  }
  double prediction_gap = 0;  // max_i ‖μx(i) − μ̂x(i)‖², (32)
  for (Index i = 0; i <= np; ++i)
    prediction_gap = std::max(
        prediction_gap, (trajectory_.state_mean[std::size_t(i)] - sol.x.col(i)).squaredNorm());
  const bool accelerate = step.alpha == 1 && iteration <= settings_.acceleration_iterations &&
                          prediction_gap >= settings_.acceleration_tolerance;
  double difference = step.difference;
  if (accelerate) {
    for (Index i = 0; i <= np; ++i) {
      p_mean_[std::size_t(i)] = sol.x.col(i);
      p_cov_[std::size_t(i)] = trajectory_.state_cov[std::size_t(i)];
    }
    for (Index i = 0; i < np; ++i) schedule_stage(i);
    difference = scheduling_difference();
  } else {
    schedule_on_simulation();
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
  if (!it.trajectory_is_best && !it.real_time_iteration) {
    const double t = now();
    if (propagate_plan()) r.merit = merit(reference);
    r.simulation_time_s += (now() - t);
  }
  has_plan_ = true;
  shift_next_ = true;
  r.plan = best_plan_;
  r.input = r.plan.col(0);
  limit_applied_input(r.input);
  r.inaccurate_stages = trajectory_.inaccurate_stages;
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
  update_rate_limits();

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
