// RiccatiSolver (qp/sparse/stage_solver.hpp): the Riccati-based dual active set on the stages.
#include "gpmpc/qp/sparse/stage_solver.hpp"

namespace gpmpc::qp {

void RiccatiSolver::setup(const StageQp& qp, const Settings& settings) {
  lifting_.setup(qp);
  Settings used = settings;
  // The slacks are decoupled variables (qp/soft_lifting.hpp): held outside the factor.
  if (lifting_.active()) used.implicit_decoupled_bounds = true;
  solver_.setup(lifting_.active() ? lifting_.lifted() : qp, used);
  solution_ = StageSolution{};
  solution_.u.setZero(qp.horizon() * qp.nu);
  solution_.x.setZero(qp.nx, qp.horizon() + 1);
  solution_.slack.setZero(lifting_.slack_count());
  solution_.active = solver_.result().active;
}

void RiccatiSolver::update(const StageQp& qp, Change what) {
  if (!lifting_.active()) return solver_.update(qp, what);
  // Refused data: the sparse solver refuses them too (a NaN), so its next solve reports it.
  if (!lifting_.update(qp, what)) return solver_.update(qp, what);
  solver_.update(lifting_.lifted(), what);
}

Status RiccatiSolver::solve() { return finish(solver_.solve()); }

Status RiccatiSolver::solve(const ActiveSet& warm) { return finish(solver_.solve(warm)); }

Status RiccatiSolver::finish(Status status) {
  const sparse::Result& r = solver_.result();
  solution_.status = status;
  solution_.iterations = r.iterations;
  const Eigen::Map<const VectorXd> u(r.u.data(), r.u.size());
  if (lifting_.active())
    solution_.max_slack = lifting_.recover(u, solution_.u, solution_.slack);
  else
    solution_.u = u;
  solution_.x = r.x;
  solution_.objective = r.objective;
  solution_.active = r.active;  // same sizes: no allocation
  return status;
}

}  // namespace gpmpc::qp
