// The QP (27) of Algorithm 1 at a frozen scheduling: (23), (25), (26).
#include "gpmpc/mpc/lpv/qp_builder.hpp"

#include <algorithm>
#include <limits>

namespace gpmpc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The rows of a polytope that bound more than one variable (the others become bounds).
std::vector<Index> general_rows(const ChanceConstraint* c) {
  std::vector<Index> rows;
  if (!c) return rows;
  for (Index j = 0; j < c->rows(); ++j)
    if (c->polytope().axis_of_row(j) < 0) rows.push_back(j);
  return rows;
}

// Tightens one side of a box [lower, upper] by the row a·v ≤ t on one variable v.
void tighten_box_side(double a, double t, double& lower, double& upper) {
  if (a > 0)
    upper = std::min(upper, t / a);
  else
    lower = std::max(lower, t / a);
}

}  // namespace

LpvQpBuilder::LpvQpBuilder(const MpcProblem& problem, MomentMethod method, bool em_mean_gradient)
    : problem_(&problem),
      gp_gradient_(method == MomentMethod::taylor ||
                   (method == MomentMethod::exact && em_mean_gradient)),
      input_constraints_(problem.input_constraints() ? &*problem.input_constraints() : nullptr),
      state_constraints_(problem.state_constraints() ? &*problem.state_constraints() : nullptr),
      input_rows_general_(general_rows(input_constraints_)),
      state_rows_general_(general_rows(state_constraints_)) {
  const GpSystem& sys = problem.system();
  const Index nx = sys.state_dim(), nu = sys.input_dim();
  // Soft state rows are all polytopic rows (the stage QP softens general rows only).
  if (state_constraints_ && problem.state_penalty()) {
    state_rows_general_.clear();
    for (Index j = 0; j < state_constraints_->rows(); ++j) state_rows_general_.push_back(j);
  }
  cost_gain_ = -2.0 * sys.output_matrix().transpose() * problem.state_weight();
  a_full_.setZero(nx, nx + nu);
  if (sys.has_gp()) gp_jacobian_.setZero(sys.gp_output_dim(), nx + nu);
  k_sigma_.setZero(nu, nx);
  input_cov_.setZero(nu, nu);
  capped_.assign(std::size_t(problem.horizon() + 1), false);
}

// Cost (25) as ½xᵀ(2CᵀQC)x − (2CᵀQr)ᵀx and ½uᵀ(2R)u; general rows as D/E rows (with their
// soft weights), box rows as bounds (written by build()).
qp::StageQp LpvQpBuilder::make_qp() const {
  const GpSystem& sys = problem_->system();
  const Index nx = sys.state_dim(), nu = sys.input_dim(), np = problem_->horizon();
  const std::optional<SoftPenalty>& penalty = problem_->state_penalty();
  qp::StageQp qp = qp::StageQp::sized(nx, nu, np);
  const MatrixXd& c = sys.output_matrix();
  const MatrixXd cqc = 2.0 * c.transpose() * problem_->state_weight() * c;
  const Index n_in = Index(input_rows_general_.size()), n_st = Index(state_rows_general_.size());
  for (Index i = 0; i < np; ++i) {
    qp::Stage& s = qp.stages[std::size_t(i)];
    s.R = 2.0 * problem_->input_weight();
    if (i > 0) s.Q = cqc;
    const Index nst = i > 0 ? n_st : 0;
    s.D.setZero(n_in + nst, nx);
    s.E.setZero(n_in + nst, nu);
    s.lower = VectorXd::Constant(n_in + nst, -kInf);
    s.upper = VectorXd::Constant(n_in + nst, kInf);
    for (Index r = 0; r < n_in; ++r)
      s.E.row(r) = input_constraints_->polytope().normals.row(input_rows_general_[std::size_t(r)]);
    for (Index r = 0; r < nst; ++r)
      s.D.row(n_in + r) =
          state_constraints_->polytope().normals.row(state_rows_general_[std::size_t(r)]);
    if (penalty && nst > 0) {
      s.soft_linear.setZero(n_in + nst);
      s.soft_quadratic.setZero(n_in + nst);
      s.soft_linear.tail(nst) = penalty->linear;
      s.soft_quadratic.tail(nst) = penalty->quadratic;
    }
  }
  qp.terminal.Q = cqc;
  qp.terminal.D.setZero(n_st, nx);
  qp.terminal.lower = VectorXd::Constant(n_st, -kInf);
  qp.terminal.upper = VectorXd::Constant(n_st, kInf);
  for (Index r = 0; r < n_st; ++r)
    qp.terminal.D.row(r) =
        state_constraints_->polytope().normals.row(state_rows_general_[std::size_t(r)]);
  if (penalty && n_st > 0) {
    qp.terminal.soft_linear = penalty->linear;
    qp.terminal.soft_quadratic = penalty->quadratic;
  }
  return qp;
}

LpvQpBuild LpvQpBuilder::build(const Scheduling& p, const Eigen::Ref<const VectorXd>& x0,
                               const Eigen::Ref<const MatrixXd>& reference, qp::StageQp& qp,
                               QpDynamics dynamics) {
  LpvQpBuild build;
  qp.x0 = x0;
  linearize_dynamics(p, dynamics, qp, build);
  set_tracking_cost(reference, qp);
  tighten_constraints(p, qp);
  for (const qp::Stage& s : qp.stages)
    build.finite =
        build.finite && s.A.allFinite() && s.B.allFinite() && s.c.allFinite() && s.q.allFinite();
  build.finite = build.finite && qp.terminal.q.allFinite();
  return build;
}

// (23): A(p), B(p) and the affine term c(p) of every stage, linearised at the scheduling.
void LpvQpBuilder::linearize_dynamics(const Scheduling& p, QpDynamics dynamics, qp::StageQp& qp,
                                      LpvQpBuild& build) {
  const GpSystem& sys = problem_->system();
  const Index nx = sys.state_dim(), nu = sys.input_dim(), np = problem_->horizon();
  const bool gp_term = sys.has_gp() && dynamics == QpDynamics::gp_model;
  // ∂μGP/∂w (Taylor, (13)) or ∂μEM/∂w (EM with em_mean_gradient) joins A; both are Gᵀ S.
  const bool gp_gradient = gp_term && gp_gradient_;
  for (Index i = 0; i < np; ++i) {
    const auto si = std::size_t(i);
    const StageLinearization& model = p.model[si];
    qp::Stage& s = qp.stages[si];
    if (gp_gradient)
      mean_dynamics_jacobian(sys, model, gp_jacobian_, a_full_);
    else
      a_full_ = model.jacobian;
    if (s.A != a_full_.leftCols(nx) || s.B != a_full_.rightCols(nu)) build.dynamics_changed = true;
    s.A = a_full_.leftCols(nx);
    s.B = a_full_.rightCols(nu);
    s.c = model.nominal;
    if (gp_term) s.c.noalias() += sys.gp_output_matrix() * model.gp.mean;
    s.c.noalias() -= s.A * p.state_mean[si];
    s.c.noalias() -= s.B * p.input_mean[si];
  }
}

// (25): the linear term −2CᵀQr of the tracking cost; its Hessian is fixed by make_qp().
void LpvQpBuilder::set_tracking_cost(const Eigen::Ref<const MatrixXd>& reference,
                                     qp::StageQp& qp) const {
  const Index np = problem_->horizon();
  for (Index i = 1; i < np; ++i)
    qp.stages[std::size_t(i)].q.noalias() = cost_gain_ * reference.col(i - 1);
  qp.terminal.q.noalias() = cost_gain_ * reference.col(np - 1);
}

// (26): the chance constraints tightened with Σx of the scheduling.
void LpvQpBuilder::tighten_constraints(const Scheduling& p, qp::StageQp& qp) {
  const Index np = problem_->horizon();
  const Index offset = Index(input_rows_general_.size());
  for (Index i = 0; i <= np; ++i) {
    const auto si = std::size_t(i);
    const bool input_capped = i < np && tighten_input_constraints(p.state_cov[si], qp.stages[si]);
    bool state_capped = false;
    if (i == np)
      state_capped = tighten_state_constraints(p.state_cov[si], qp.terminal.x_lower,
                                               qp.terminal.x_upper, qp.terminal.upper, 0);
    else if (i > 0)
      state_capped = tighten_state_constraints(p.state_cov[si], qp.stages[si].x_lower,
                                               qp.stages[si].x_upper, qp.stages[si].upper, offset);
    capped_[si] = input_capped || state_capped;
  }
}

bool LpvQpBuilder::tighten_input_constraints(const MatrixXd& state_cov, qp::Stage& s) {
  const ChanceConstraint* in = input_constraints_;
  if (!in) return false;
  const MatrixXd& k = problem_->system().feedback_gain();
  k_sigma_.noalias() = k * state_cov;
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

// The state rows of a stage: box rows into [x_lower, x_upper], general rows into upper from
// `offset` on (after the stage's general input rows).
bool LpvQpBuilder::tighten_state_constraints(const MatrixXd& state_cov, VectorXd& x_lower,
                                             VectorXd& x_upper, VectorXd& upper,
                                             Index offset) const {
  const ChanceConstraint* st = state_constraints_;
  if (!st) return false;
  const auto& poly = st->polytope();
  bool capped = false, row_capped = false;
  x_lower.setConstant(-kInf);
  x_upper.setConstant(kInf);
  // Soft rows are all general rows (the stage QP softens those only): no state box then.
  for (Index j = 0; j < poly.rows() && !problem_->state_penalty(); ++j) {
    const Index axis = poly.axis_of_row(j);
    if (axis < 0) continue;
    const double t = st->tightened_bound(j, state_cov, &row_capped);
    capped = capped || row_capped;
    tighten_box_side(poly.normals(j, axis), t, x_lower[axis], x_upper[axis]);
  }
  for (std::size_t r = 0; r < state_rows_general_.size(); ++r) {
    upper[offset + Index(r)] = st->tightened_bound(state_rows_general_[r], state_cov, &row_capped);
    capped = capped || row_capped;
  }
  return capped;
}

}  // namespace gpmpc
