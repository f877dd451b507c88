/// \file
/// RiccatiSolver: the StageQpSolver that solves the stage QP with the Riccati-based dual active
/// set (qp/sparse/solver.hpp), without condensing. Its dense mirror is CondensingSolver
/// (qp/dense/stage_solver.hpp).
#pragma once

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/soft_lifting.hpp"
#include "gpmpc/qp/sparse/solver.hpp"
#include "gpmpc/qp/stage_qp.hpp"
#include "gpmpc/qp/stage_solver.hpp"

namespace gpmpc::qp {

/// Sparse implementation of StageQpSolver: sparse::Solver (Riccati-based dual active set) on
/// the stage form, no condensing (soft rows through SoftLifting). Change::vectors costs one Riccati
/// solve and does not allocate; Change::all refactorises in O(Np·(nx + nu)³).
class RiccatiSolver final : public StageQpSolver {
 public:
  void setup(const StageQp& qp, const Settings& settings = {}) override {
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
  void update(const StageQp& qp, Change what) override {
    if (!lifting_.active()) return solver_.update(qp, what);
    // Refused data: the sparse solver refuses them too (a NaN), so its next solve reports it.
    if (!lifting_.update(qp, what)) return solver_.update(qp, what);
    solver_.update(lifting_.lifted(), what);
  }
  Status solve() override { return finish(solver_.solve()); }
  Status solve(const ActiveSet& warm) override { return finish(solver_.solve(warm)); }
  const StageSolution& solution() const override { return solution_; }

  /// The sparse solver (its result carries the multipliers).
  const sparse::Solver& sparse_solver() const { return solver_; }

 private:
  Status finish(Status status) {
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

  SoftLifting lifting_;
  sparse::Solver solver_;
  StageSolution solution_;
};

}  // namespace gpmpc::qp
