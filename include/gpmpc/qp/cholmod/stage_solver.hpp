/// \file
/// MultipleShootingSolver: the StageQpSolver that solves the multiple-shooting form of the stage
/// QP (qp/multiple_shooting.hpp) with the CHOLMOD-based dual active set (qp/cholmod/solver.hpp),
/// so that rows coupling stages — input-rate limits — can be added. Its siblings are
/// CondensingSolver (qp/dense/stage_solver.hpp) and RiccatiSolver (qp/sparse/stage_solver.hpp).
#pragma once

#include <utility>

#include "gpmpc/qp/cholmod/solver.hpp"
#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/multiple_shooting.hpp"
#include "gpmpc/qp/soft_lifting.hpp"
#include "gpmpc/qp/stage_qp.hpp"
#include "gpmpc/qp/stage_solver.hpp"

namespace gpmpc::qp {

/// Multiple-shooting implementation of StageQpSolver, with optional input-rate limits (soft rows
/// through SoftLifting, whose slacks are never rate-limited). Change::vectors refills the
/// vectors of the sparse QP and costs one CHOLMOD solve, without allocating; Change::all
/// rebuilds the matrices and refactorises (allocates).
///
/// Its active set is in the indexing of the multiple-shooting QP (bounds on (u₀, x₁, …, x_N),
/// then its rows), not the shared indexing of the other two: warm starts are exchanged with
/// itself only.
class MultipleShootingSolver final : public StageQpSolver {
 public:
  MultipleShootingSolver() = default;
  /// A solver whose problems carry the rate rows of `rates` (validated at setup()), as
  /// set_rate_limits(rates) before setup().
  explicit MultipleShootingSolver(RateLimits rates) : rates_(std::move(rates)) {}

  void setup(const StageQp& qp, const Settings& settings = {}) override {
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

  /// As StageQpSolver::update(). The rate limits' values (set_rate_limits()) are vector data.
  void update(const StageQp& qp, Change what) override {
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

  /// The rate limits of the problems it solves (StageQpSolver::set_rate_limits()): before
  /// setup() any (they replace the constructor's; setup() validates them), after it values with
  /// the rows of setup() (the next update() takes them). Returns false and keeps its limits for
  /// other rows or invalid values (rate_limits_problem()). Does not allocate after setup().
  bool set_rate_limits(const RateLimits& rates) override {
    return take_rate_limits(rates, set_up_, rates_, lifted_rates_);
  }
  /// The rate limits of the problems it solves.
  const RateLimits& rate_limits() const { return rates_; }

  /// Solves from the dynamics rows: every feasible point has them active, and an equality
  /// entering the active set at the start costs its Gram column only, not an iteration each
  /// (with its solve for the constraint values). Does not allocate.
  Status solve() override { return finish(solver_.solve(dynamics_)); }
  Status solve(const ActiveSet& warm) override { return finish(solver_.solve(warm)); }
  const StageSolution& solution() const override { return solution_; }

  /// The sparse solver (its result carries the multipliers of the multiple-shooting QP).
  const cholmod::Solver& sparse_solver() const { return solver_; }
  /// The multiple-shooting QP of the last setup/update.
  const cholmod::Qp& sparse_qp() const { return sparse_; }

 private:
  /// The rate limits on the lifted inputs (u, σ): the slacks are not limited.
  void lift_rates(Index nu) {
    lifted_rates_ = lift_rate_limits(rates_, lifting_.active() ? lifting_.lifted().nu : nu);
  }

  /// Whether `hard` is valid and has the sizes of setup(), so that its multiple-shooting data
  /// can be written in place. Does not allocate.
  bool fits(const StageQp& hard) const {
    return hard.is_valid() && hard.nu * hard.horizon() == lifted_u_.size() &&
           multiple_shooting_layout(hard).variables() == sparse_.n() &&
           multiple_shooting_rows(hard, lifted_rates_) == sparse_.m();
  }

  Status finish(Status status) {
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
  Index horizon() const { return solution_.x.cols() - 1; }

  RateLimits rates_, lifted_rates_;
  bool set_up_ = false;  ///< setup() fixed the rate rows
  SoftLifting lifting_;
  cholmod::Qp sparse_;   ///< the multiple-shooting QP handed to the solver
  cholmod::Qp refused_;  ///< what the solver is handed for data it cannot take
  cholmod::Solver solver_;
  StageSolution solution_;
  VectorXd lifted_u_;  ///< Np·(nu + ns), the inputs of the (lifted) problem
  VectorXd x0_;
  ActiveSet dynamics_;  ///< the dynamics rows active (the start of solve())
};

}  // namespace gpmpc::qp
