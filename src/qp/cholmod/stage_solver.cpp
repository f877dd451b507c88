// MultipleShootingSolver (qp/cholmod/stage_solver.hpp): the multiple-shooting QP and the
// CHOLMOD-based dual active set.
#include "gpmpc/qp/cholmod/stage_solver.hpp"

#include <cstddef>

namespace gpmpc::qp {

void MultipleShootingSolver::setup(const StageQp& qp, const Settings& settings) {
  validate(rates_, qp.nu);
  lifting_.setup(qp);
  Settings used = settings;
  if (lifting_.active()) used.implicit_decoupled_bounds = true;
  lift_rates(qp.nu);
  const StageQp& hard = lifting_.active() ? lifting_.lifted() : qp;
  sparse_ = multiple_shooting_qp(hard, lifted_rates_);
  solver_.setup(sparse_, used);
  solution_ = StageSolution{};
  solution_.u.setZero(qp.horizon() * qp.nu);
  solution_.x.setZero(qp.nx, qp.horizon() + 1);
  solution_.slack.setZero(lifting_.slack_count());
  solution_.active = solver_.result().active;
  lifted_u_.setZero(hard.horizon() * hard.nu);
  x0_ = qp.x0;
  dynamics_ = solution_.active;
  for (Index i = 0, row = 0; i < hard.horizon(); ++i) {
    for (Index k = 0; k < hard.nx; ++k)
      dynamics_.rows[static_cast<std::size_t>(row + k)] = Side::upper;
    row += hard.nx + hard.stages[static_cast<std::size_t>(i)].D.rows();
  }
  // What update() hands the sparse solver for data it cannot take: vectors of the wrong size.
  refused_ = cholmod::Qp::sized(sparse_.n(), 0);
  refused_.f.resize(0);
  set_up_ = true;
}

void MultipleShootingSolver::update(const StageQp& qp, Change what) {
  const StageQp* hard = &qp;
  if (lifting_.active()) {
    // Refused data leave the lifted problem as it was; the solver then refuses it too.
    if (!lifting_.update(qp, what)) return solver_.update(refused_, what);
    hard = &lifting_.lifted();
  }
  if (!fits(*hard)) return solver_.update(refused_, what);
  x0_ = qp.x0;
  if (what == Change::all)
    sparse_ = multiple_shooting_qp(*hard, lifted_rates_);
  else
    multiple_shooting_vectors(*hard, lifted_rates_, sparse_);
  solver_.update(sparse_, what);
}

bool MultipleShootingSolver::set_rate_limits(const RateLimits& rates) {
  return take_rate_limits(rates, set_up_, rates_, lifted_rates_);
}

Status MultipleShootingSolver::solve() { return finish(solver_.solve(dynamics_)); }

Status MultipleShootingSolver::solve(const ActiveSet& warm) { return finish(solver_.solve(warm)); }

void MultipleShootingSolver::lift_rates(Index nu) {
  lifted_rates_ = lift_rate_limits(rates_, lifting_.active() ? lifting_.lifted().nu : nu);
}

bool MultipleShootingSolver::fits(const StageQp& hard) const {
  return hard.is_valid() && hard.nu * hard.horizon() == lifted_u_.size() &&
         multiple_shooting_layout(hard).variables() == sparse_.n() &&
         multiple_shooting_rows(hard, lifted_rates_) == sparse_.m();
}

Status MultipleShootingSolver::finish(Status status) {
  const cholmod::Result& r = solver_.result();
  solution_.status = status;
  solution_.iterations = r.iterations;
  const MultipleShootingLayout z{solution_.x.rows(), lifted_u_.size() / horizon(), horizon()};
  for (Index i = 0; i < horizon(); ++i) {
    lifted_u_.segment(i * z.nu, z.nu) = r.x.segment(z.input(i), z.nu);
    solution_.x.col(i + 1) = r.x.segment(z.state(i + 1), z.nx);
  }
  solution_.x.col(0) = x0_;
  if (lifting_.active())
    solution_.max_slack = lifting_.recover(lifted_u_, solution_.u, solution_.slack);
  else
    solution_.u = lifted_u_;
  solution_.objective = r.objective;
  solution_.active = r.active;  // same sizes: no allocation
  return status;
}

}  // namespace gpmpc::qp
