// Iterated LPV-MPC, Algorithm 1 of the paper (eq. (23)–(32)).
#include "gpmpc/mpc/lpv_mpc.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "gpmpc/mpc/plan.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"

namespace gpmpc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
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
  if (scheduling_changes_dynamics(problem, settings)) return std::make_unique<qp::RiccatiSolver>();
  return std::make_unique<qp::CondensingSolver>();
}

LpvMpc::LpvMpc(const MpcProblem& problem, LpvSettings settings,
               std::unique_ptr<qp::StageQpSolver> solver)
    : problem_(&problem),
      settings_(std::move(settings)),
      solver_(solver ? std::move(solver) : default_qp_solver(problem, settings_)),
      propagator_(problem.system(), problem.horizon()) {
  if (settings_.max_iterations < 1)
    throw std::invalid_argument("LPV-MPC: max_iterations (nloop) must be >= 1");
  if (settings_.acceleration_iterations < 0)
    throw std::invalid_argument("LPV-MPC: acceleration_iterations (nacc) must be >= 0");
  if (!(settings_.scheduling_tolerance > 0))
    throw std::invalid_argument("LPV-MPC: scheduling_tolerance (eps_p) must be > 0");
  if (settings_.line_search_trials < 0)
    throw std::invalid_argument("LPV-MPC: line_search_trials must be >= 0");
  if (!(settings_.constraint_penalty >= 0) || !std::isfinite(settings_.constraint_penalty))
    throw std::invalid_argument("LPV-MPC: constraint_penalty must be finite and >= 0");
  const GpSystem& sys = problem.system();
  const Index nx = sys.state_dim(), nu = sys.input_dim(), np = problem.horizon();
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

  // The input box implied by axis-aligned input rows bounds every applied input.
  RowSplit rows;
  const ChanceConstraint* in =
      problem.input_constraints() ? &*problem.input_constraints() : nullptr;
  const ChanceConstraint* st =
      problem.state_constraints() ? &*problem.state_constraints() : nullptr;
  if (in) {
    in->polytope().implied_box(input_box_lower_, input_box_upper_);
  } else {
    input_box_lower_ = VectorXd::Constant(nu, -kInf);
    input_box_upper_ = VectorXd::Constant(nu, kInf);
  }
  rows.split(in);
  input_rows_general_ = rows.general;
  rows.split(st);
  state_rows_general_ = rows.general;
  // Soft state rows are all polytopic rows (the stage QP softens those only), at stages 1..Np.
  const std::optional<SoftPenalty>& penalty = problem.state_penalty();
  if (st && penalty) {
    state_rows_general_.clear();
    for (Index j = 0; j < st->rows(); ++j) state_rows_general_.push_back(j);
  }

  // The QP's fixed structure: cost (25) as ½xᵀ(2CᵀQC)x − (2CᵀQr)ᵀx and ½uᵀ(2R)u; general
  // rows as D/E rows, box rows as bounds.
  qp_ = qp::StageQp::sized(nx, nu, np);
  const MatrixXd& c = sys.output_matrix();
  const MatrixXd cqc = 2.0 * c.transpose() * problem.state_weight() * c;
  const Index n_in = Index(input_rows_general_.size()), n_st = Index(state_rows_general_.size());
  for (Index i = 0; i < np; ++i) {
    qp::Stage& s = qp_.stages[std::size_t(i)];
    s.R = 2.0 * problem.input_weight();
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
  cost_gain_ = -2.0 * c.transpose() * problem.state_weight();
  k_sigma_.setZero(nu, nx);
  input_cov_.setZero(nu, nu);
  output_weight_ = c.transpose() * problem.state_weight() * c;
  input_weight_ = sys.feedback_gain().transpose() * problem.input_weight() * sys.feedback_gain();
  output_error_.setZero(c.rows());
  weighted_error_.setZero(c.rows());
  weighted_input_.setZero(nu);
  if (sys.has_gp()) gp_jacobian_.setZero(sys.gp_output_dim(), nx + nu);
  result_.scheduling_difference.reserve(std::size_t(settings_.max_iterations));
  result_.accelerated.reserve(std::size_t(settings_.max_iterations));
  result_.step_length.reserve(std::size_t(settings_.max_iterations));
  result_.plan.setZero(nu, np);
  result_.input.setZero(nu);
  result_.chance_level_capped.assign(std::size_t(np + 1), false);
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
  const GpSystem& sys = problem_->system();
  const Index np = problem_->horizon();
  const MatrixXd& c = sys.output_matrix();
  const bool traces = problem_->variance_cost();
  double cost = 0;
  for (Index i = 1; i <= np; ++i) {  // (20): E‖r − Cx‖²_Q over the horizon
    const auto si = std::size_t(i);
    output_error_ = reference.col(i - 1);
    output_error_.noalias() -= c * trajectory_.state_mean[si];
    weighted_error_.noalias() = problem_->state_weight() * output_error_;
    cost += output_error_.dot(weighted_error_);
    if (traces) cost += output_weight_.cwiseProduct(trajectory_.state_cov[si]).sum();
  }
  for (Index i = 0; i < np; ++i) {  // E‖u‖²_R with u = μu + K(x − μx)
    const auto si = std::size_t(i);
    weighted_input_.noalias() = problem_->input_weight() * trajectory_.input_mean[si];
    cost += trajectory_.input_mean[si].dot(weighted_input_);
    if (traces) cost += input_weight_.cwiseProduct(trajectory_.state_cov[si]).sum();
  }
  double violation = 0;
  if (const auto& st = problem_->state_constraints(); st && settings_.constraint_penalty > 0)
    for (Index i = 1; i <= np; ++i) {
      const auto si = std::size_t(i);
      for (Index j = 0; j < st->rows(); ++j)
        violation += std::max(0.0, st->polytope().normals.row(j).dot(trajectory_.state_mean[si]) -
                                       st->tightened_bound(j, trajectory_.state_cov[si]));
    }
  if (const auto& in = problem_->input_constraints(); in && settings_.constraint_penalty > 0)
    for (Index i = 0; i < np; ++i) {
      const auto si = std::size_t(i);
      k_sigma_.noalias() = sys.feedback_gain() * trajectory_.state_cov[si];
      input_cov_.noalias() = k_sigma_ * sys.feedback_gain().transpose();  // K Σx Kᵀ
      for (Index j = 0; j < in->rows(); ++j)
        violation += std::max(0.0, in->polytope().normals.row(j).dot(trajectory_.input_mean[si]) -
                                       in->tightened_bound(j, input_cov_));
    }
  const double m = cost + settings_.constraint_penalty * violation;
  return std::isfinite(m) ? m : kInf;
}

bool LpvMpc::propagate_plan() {
  return propagator_.propagate(settings_.method, x0_, plan_, trajectory_) ==
         PropagationStatus::success;
}

// (23) + (25) + (26) at the current scheduling.
bool LpvMpc::build_qp(const Eigen::Ref<const MatrixXd>& reference, bool nominal_only) {
  const GpSystem& sys = problem_->system();
  const Index nx = sys.state_dim(), nu = sys.input_dim(), np = problem_->horizon();
  const MatrixXd& k = sys.feedback_gain();
  // ∂μGP/∂w (Taylor, (13)) or ∂μEM/∂w (EM with em_mean_gradient) joins A; both are Gᵀ S.
  const bool gp_term = sys.has_gp() && !nominal_only;
  const bool gp_gradient =
      gp_term && (settings_.method == MomentMethod::taylor ||
                  (settings_.method == MomentMethod::exact && settings_.em_mean_gradient));
  qp_.x0 = x0_;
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
    if (i > 0) s.q.noalias() = cost_gain_ * reference.col(i - 1);
  }
  qp_.terminal.q.noalias() = cost_gain_ * reference.col(np - 1);

  // Tightened constraints (26) with Σx from the scheduling.
  const ChanceConstraint* in =
      problem_->input_constraints() ? &*problem_->input_constraints() : nullptr;
  const ChanceConstraint* stc =
      problem_->state_constraints() ? &*problem_->state_constraints() : nullptr;
  const Index n_in = Index(input_rows_general_.size());
  for (Index i = 0; i <= np; ++i) {
    const auto si = std::size_t(i);
    const MatrixXd& sigma = p_cov_[si];
    bool capped = false, row_capped = false;
    if (i < np && in) {
      qp::Stage& s = qp_.stages[si];
      k_sigma_.noalias() = k * sigma;
      input_cov_.noalias() = k_sigma_ * k.transpose();  // K Σx Kᵀ
      const auto& poly = in->polytope();
      s.u_lower.setConstant(-kInf);
      s.u_upper.setConstant(kInf);
      for (Index j = 0; j < poly.rows(); ++j) {
        const double t = in->tightened_bound(j, input_cov_, &row_capped);
        capped = capped || row_capped;
        const Index axis = poly.axis_of_row(j);
        if (axis >= 0) {
          const double a = poly.normals(j, axis);
          if (a > 0)
            s.u_upper[axis] = std::min(s.u_upper[axis], t / a);
          else
            s.u_lower[axis] = std::max(s.u_lower[axis], t / a);
        }
      }
      for (Index r = 0; r < n_in; ++r) {
        const Index j = input_rows_general_[std::size_t(r)];
        s.upper[r] = in->tightened_bound(j, input_cov_, &row_capped);
        capped = capped || row_capped;
      }
    }
    if (i > 0 && stc) {
      const auto& poly = stc->polytope();
      VectorXd& xl = i < np ? qp_.stages[si].x_lower : qp_.terminal.x_lower;
      VectorXd& xu = i < np ? qp_.stages[si].x_upper : qp_.terminal.x_upper;
      xl.setConstant(-kInf);
      xu.setConstant(kInf);
      for (Index j = 0; j < poly.rows() && !problem_->state_penalty(); ++j) {
        const Index axis = poly.axis_of_row(j);
        if (axis < 0) continue;
        const double t = stc->tightened_bound(j, sigma, &row_capped);
        capped = capped || row_capped;
        const double a = poly.normals(j, axis);
        if (a > 0)
          xu[axis] = std::min(xu[axis], t / a);
        else
          xl[axis] = std::max(xl[axis], t / a);
      }
      VectorXd& upper = i < np ? qp_.stages[si].upper : qp_.terminal.upper;
      const Index offset = i < np ? n_in : 0;
      for (std::size_t r = 0; r < state_rows_general_.size(); ++r) {
        const Index j = state_rows_general_[r];
        upper[offset + Index(r)] = stc->tightened_bound(j, sigma, &row_capped);
        capped = capped || row_capped;
      }
    }
    result_.chance_level_capped[si] = capped;
  }
  // A scheduling far outside the model's scale (e.g. a finite but absurd measured state) can
  // overflow the linearisation: such a QP is not handed to the solver (which would reject it).
  for (Index i = 0; i < np; ++i) {
    const qp::Stage& s = qp_.stages[std::size_t(i)];
    if (!s.A.allFinite() || !s.B.allFinite() || !s.c.allFinite() || !s.q.allFinite()) return false;
  }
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

bool LpvMpc::try_nominal_plan(const Eigen::Ref<const MatrixXd>& reference, double zero_merit,
                              double& nominal_merit) {
  // The scheduling is (28) with Σx = 0, so the constraints are not tightened.
  auto t = Clock::now();
  const bool built = build_qp(reference, /*nominal_only=*/true);
  const qp::Status qs = built ? solve_qp(/*warm=*/false) : qp::Status::invalid_data;
  result_.qp_time_s += seconds_since(t);
  if (qs != qp::Status::optimal) return false;
  t = Clock::now();
  const qp::StageSolution& sol = solver_->solution();
  plan_ = Eigen::Map<const MatrixXd>(sol.u.data(), plan_.rows(), plan_.cols());
  clip_to_box(plan_, input_box_lower_, input_box_upper_);
  nominal_merit = propagate_plan() ? merit(reference) : kInf;
  result_.simulation_time_s += seconds_since(t);
  if (nominal_merit < zero_merit) return true;
  plan_.setZero();
  clip_to_box(plan_, input_box_lower_, input_box_upper_);
  return false;
}

const LpvResult& LpvMpc::step(const Eigen::Ref<const VectorXd>& state,
                              const Eigen::Ref<const MatrixXd>& reference) {
  const auto start = Clock::now();
  const GpSystem& sys = problem_->system();
  const Index nx = sys.state_dim(), np = problem_->horizon();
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

  const bool valid = state.size() == nx && state.allFinite() &&
                     reference.rows() == sys.output_dim() && reference.cols() == np &&
                     reference.allFinite();
  if (!valid) {  // apply the shifted plan, clipped: finite and inside the box
    r.status = LpvStatus::invalid_input;
    if (has_plan_ && shift_next_) shift_plan(plan_);
    shift_next_ = has_plan_;
    r.plan = plan_;
    clip_to_box(r.plan, input_box_lower_, input_box_upper_);
    r.input = r.plan.col(0);
    r.total_time_s = seconds_since(start);
    return r;
  }
  x0_ = state;

  // The initial scheduling: (28) at the first step, the shifted plan (30) re-simulated later.
  auto t = Clock::now();
  bool simulated = false;
  if (has_plan_) {
    if (shift_next_) shift_plan(plan_);
    clip_to_box(plan_, input_box_lower_, input_box_upper_);
    simulated = propagate_plan();
  }
  if (simulated) {
    for (Index i = 0; i <= np; ++i) {
      p_mean_[std::size_t(i)] = trajectory_.state_mean[std::size_t(i)];
      p_cov_[std::size_t(i)] = trajectory_.state_cov[std::size_t(i)];
    }
    for (Index i = 0; i < np; ++i) p_stage_[std::size_t(i)] = trajectory_.stage[std::size_t(i)];
  } else {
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
  clip_to_box(plan_, input_box_lower_, input_box_upper_);
  best_plan_ = plan_;
  // The merit of the plan the line search starts from. (28) is not a simulation: its plan
  // (zero, clipped) is simulated for its merit only, so that the first QP's step must also beat
  // doing nothing; on a long horizon the first linearisation at rest can otherwise predict a
  // plan whose simulation diverges. The scheduling stays (28).
  bool trajectory_is_best = simulated || propagate_plan();  // trajectory_ simulates best_plan_
  double current_merit = trajectory_is_best ? merit(reference) : kInf;
  r.simulation_time_s += seconds_since(t);
  const bool warm_started = simulated;
  if (!simulated && settings_.cold_start == ColdStart::nominal_plan) {
    double nominal_merit = kInf;
    if (try_nominal_plan(reference, current_merit, nominal_merit)) {
      // Start from the nominal plan as from a warm start: scheduled on its simulation.
      r.nominal_start = simulated = trajectory_is_best = true;
      current_merit = nominal_merit;
      best_plan_ = plan_;
      for (Index i = 0; i <= np; ++i) {
        p_mean_[std::size_t(i)] = trajectory_.state_mean[std::size_t(i)];
        p_cov_[std::size_t(i)] = trajectory_.state_cov[std::size_t(i)];
      }
      for (Index i = 0; i < np; ++i) p_stage_[std::size_t(i)] = trajectory_.stage[std::size_t(i)];
    } else if (trajectory_is_best) {
      t = Clock::now();  // trajectory_ simulates the zero plan again
      trajectory_is_best = propagate_plan();
      r.simulation_time_s += seconds_since(t);
    }
  }
  double best_merit = current_merit;

  r.status = LpvStatus::not_converged;
  bool warm = false;
  // The scheduling change a full step must stay below to be accepted without a merit
  // decrease: that of the last accepted step, divided by its α (the change its full step
  // would have made, to first order). A warm start (the shifted plan, close to the previous
  // step's fixed point) accepts its first full step; the cold start (28) must decrease the
  // merit (−1: no step contracts), and so must the first step from the nominal plan, which is
  // not a fixed point of the iteration.
  double previous_difference = warm_started ? kInf : -1;
  bool rest_scheduling = !simulated;  // the scheduling is (28), not a simulation
  for (int l = 1; l <= settings_.max_iterations; ++l) {
    // QP (27) at the frozen scheduling.
    t = Clock::now();
    if (!build_qp(reference)) {
      r.status = LpvStatus::propagation_failed;
      r.qp_time_s += seconds_since(t);
      break;
    }
    // A QP the solver rejects is a failed step, reported as qp_failed below.
    const qp::Status qs = solve_qp(warm);
    r.qp_status = qs;
    r.qp_time_s += seconds_since(t);
    ++r.iterations;
    if (qs != qp::Status::optimal) {
      r.status = LpvStatus::qp_failed;
      break;
    }
    warm = true;
    const qp::StageSolution& sol = solver_->solution();
    r.max_slack = sol.max_slack;
    qp_plan_ = Eigen::Map<const MatrixXd>(sol.u.data(), sys.input_dim(), np);

    // Line search on the input update: simulate (12) with plan + α (plan_QP − plan).
    t = Clock::now();
    for (Index i = 0; i < np; ++i)
      p_input_old_[std::size_t(i)] = trajectory_.input_mean[std::size_t(i)];
    base_plan_ = plan_;
    const int trials = std::max(1, settings_.line_search_trials);
    double alpha = 1, trial_merit = kInf, difference = kInf;
    bool accepted = false, simulated_any = false;
    for (int trial = 0; trial < trials; ++trial) {
      if (trial == 0) {
        plan_ = qp_plan_;
      } else {
        alpha *= 0.5;
        plan_ = base_plan_ + alpha * (qp_plan_ - base_plan_);
      }
      trajectory_is_best = false;
      if (!propagate_plan()) continue;
      simulated_any = true;
      trial_merit = merit(reference);
      difference = simulation_difference();
      // A full step is also accepted when the iteration contracts (its scheduling change is
      // below the previous one's): the fixed point of (23)-(27) is not the merit's minimiser
      // (Σx and the GP term in c(p) are frozen), so near it the merit may rise by the gap.
      accepted = settings_.line_search_trials == 0 || trial_merit < current_merit ||
                 (trial == 0 && (difference < settings_.scheduling_tolerance ||
                                 difference < previous_difference));
      if (accepted) break;
    }
    if (!accepted) {
      r.step_length.push_back(0);
      plan_ = base_plan_;
      // (28) linearises at rest, not along the start plan's trajectory, so its QP step need
      // not descend: schedule on the start plan's simulation once and try again.
      if (simulated_any && rest_scheduling && propagate_plan()) {
        rest_scheduling = false;
        trajectory_is_best = true;
        r.scheduling_difference.push_back(simulation_difference());
        r.accelerated.push_back(false);
        for (Index i = 0; i <= np; ++i) {
          p_mean_[std::size_t(i)] = trajectory_.state_mean[std::size_t(i)];
          p_cov_[std::size_t(i)] = trajectory_.state_cov[std::size_t(i)];
        }
        for (Index i = 0; i < np; ++i) p_stage_[std::size_t(i)] = trajectory_.stage[std::size_t(i)];
        r.simulation_time_s += seconds_since(t);
        continue;
      }
      r.simulation_time_s += seconds_since(t);
      if (!simulated_any) r.status = LpvStatus::propagation_failed;
      break;
    }
    rest_scheduling = false;
    r.step_length.push_back(alpha);
    current_merit = trial_merit;
    previous_difference = difference / alpha;
    const bool fixed_point = difference < alpha * settings_.scheduling_tolerance;
    if (trial_merit < best_merit || fixed_point) {
      best_merit = trial_merit;
      best_plan_ = plan_;
      trajectory_is_best = true;
    }

    // Update the scheduling from the accepted simulation (or the QP's prediction, (31)).
    for (Index i = 0; i <= np; ++i) {
      p_mean_old_[std::size_t(i)] = p_mean_[std::size_t(i)];
      p_cov_old_[std::size_t(i)] = p_cov_[std::size_t(i)];
    }
    double prediction_gap = 0;  // max_i ‖μx(i) − μ̂x(i)‖², (32)
    for (Index i = 0; i <= np; ++i)
      prediction_gap = std::max(
          prediction_gap, (trajectory_.state_mean[std::size_t(i)] - sol.x.col(i)).squaredNorm());
    const bool accelerate = alpha == 1 && l <= settings_.acceleration_iterations &&
                            prediction_gap >= settings_.acceleration_tolerance;
    for (Index i = 0; i <= np; ++i) {
      if (accelerate)
        p_mean_[std::size_t(i)] = sol.x.col(i);
      else
        p_mean_[std::size_t(i)] = trajectory_.state_mean[std::size_t(i)];
      p_cov_[std::size_t(i)] = trajectory_.state_cov[std::size_t(i)];
    }
    if (accelerate)
      for (Index i = 0; i < np; ++i) schedule_stage(i);
    else
      for (Index i = 0; i < np; ++i) p_stage_[std::size_t(i)] = trajectory_.stage[std::size_t(i)];
    const double diff = accelerate ? scheduling_difference() : difference;
    r.scheduling_difference.push_back(diff);
    r.accelerated.push_back(accelerate);
    r.simulation_time_s += seconds_since(t);
    if (diff < alpha * settings_.scheduling_tolerance) {
      r.status = LpvStatus::converged;
      break;
    }
  }

  // The applied plan's prediction: re-simulated if the last simulation was another plan's.
  plan_ = best_plan_;
  r.merit = best_merit;
  if (!trajectory_is_best) {
    t = Clock::now();
    if (propagate_plan()) r.merit = merit(reference);
    r.simulation_time_s += seconds_since(t);
  }
  has_plan_ = true;
  shift_next_ = true;
  r.plan = best_plan_;
  r.input = r.plan.col(0);
  clip_to_box(r.input, input_box_lower_, input_box_upper_);
  r.total_time_s = seconds_since(start);
  return r;
}

}  // namespace gpmpc
