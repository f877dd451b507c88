// CondensingSolver (qp/dense/stage_solver.hpp): condensing and the dense dual active set.
#include "gpmpc/qp/dense/stage_solver.hpp"

namespace gpmpc::qp {

void CondensingSolver::setup(const StageQp& problem, const Settings& settings) {
  lifting_.setup(problem);  // throws on malformed stage data
  validate(rates_, problem.nu);
  const StageQp& qp = lifting_.active() ? lifting_.lifted() : problem;
  lifted_rates_ = lift_rate_limits(rates_, qp.nu);
  condenser_.setup(qp, dense_, lifted_rates_);
  Settings used = settings;
  // The slacks are decoupled variables (qp/soft_lifting.hpp): held outside the factor.
  if (lifting_.active()) used.implicit_decoupled_bounds = true;
  if (dense_.has_valid_matrices() && dense_.has_valid_vectors()) {
    solver_.setup(dense_, used);
  } else {
    // Valid stage data whose condensing overflowed (model values far outside their scale)
    // are not misuse: size the solver on a placeholder and refuse the condensed data as an
    // update would (the solves return invalid_data until an update(Change::all) is taken).
    solver_.setup(dense::Qp::sized(dense_.n(), dense_.m()), used);
    solver_.update(dense_, Change::all);
  }
  if (!lifting_.active()) problem_ = problem;
  matrices_fit_ = vectors_fit_ = true;
  solution_ = StageSolution{};
  solution_.u.setZero(problem.horizon() * problem.nu);
  solution_.x.setZero(qp.nx, qp.horizon() + 1);
  solution_.slack.setZero(lifting_.slack_count());
  solution_.active = solver_.result().active;  // sized, as RiccatiSolver's: a warm start's shape
  set_up_ = true;
}

bool CondensingSolver::set_rate_limits(const RateLimits& rates) {
  if (!take_rate_limits(rates, set_up_, rates_, lifted_rates_)) return false;
  return !set_up_ || condenser_.set_rate_values(lifted_rates_);
}

void CondensingSolver::update(const StageQp& problem, Change what) {
  if (lifting_.active() && !lifting_.update(problem, what)) {
    vectors_fit_ = false;
    if (what == Change::all) matrices_fit_ = false;
    return;
  }
  const StageQp& qp = lifting_.active() ? lifting_.lifted() : problem;
  // The stage data are checked by the dense solver on the condensed data (a NaN or Inf
  // reaches them); a structure the condensing cannot take is refused here.
  // Refused matrices stay refused until a Change::all is taken, as in the solvers.
  if (what == Change::all) {
    vectors_fit_ = matrices_fit_ = condenser_.update_matrices(qp, dense_);
    if (matrices_fit_) solver_.update(dense_, Change::all);
  } else {
    vectors_fit_ = condenser_.update_vectors(qp, dense_);
    if (vectors_fit_) solver_.update(dense_, Change::vectors);
  }
  if (!vectors_fit_ || lifting_.active()) return;  // the lifting keeps its own copy
  if (what == Change::all)
    problem_ = problem;  // same sizes: the assignments reuse the storage
  else
    problem_.copy_vectors_from(problem);
}

Status CondensingSolver::solve() { return finish(fits() ? solver_.solve() : refused()); }

Status CondensingSolver::solve(const ActiveSet& warm) {
  return finish(fits() ? solver_.solve(warm) : refused());
}

Status CondensingSolver::refused() {
  solution_.status = Status::invalid_data;
  solution_.iterations = 0;
  return Status::invalid_data;
}

Status CondensingSolver::finish(Status status) {
  if (status == Status::invalid_data || status == Status::not_convex) {
    solution_.status = status;  // not solved: the solution keeps its values
    solution_.iterations = 0;
    return status;
  }
  const dense::Result& r = solver_.result();
  solution_.status = status;
  solution_.iterations = r.iterations;
  solution_.active = r.active;  // same sizes every time: no allocation
  solution_.objective = r.objective;
  simulate(lifting_.active() ? lifting_.lifted() : problem_, r.x, solution_.x);
  if (lifting_.active())
    solution_.max_slack = lifting_.recover(r.x, solution_.u, solution_.slack);
  else
    solution_.u = r.x;
  return status;
}

}  // namespace gpmpc::qp
