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

  void setup(const StageQp& qp, const Settings& settings = {}) override;

  /// As StageQpSolver::update(). The rate limits' values (set_rate_limits()) are vector data.
  void update(const StageQp& qp, Change what) override;

  /// The rate limits of the problems it solves (StageQpSolver::set_rate_limits()): before
  /// setup() any (they replace the constructor's; setup() validates them), after it values with
  /// the rows of setup() (the next update() takes them). Returns false and keeps its limits for
  /// other rows or invalid values (rate_limits_problem()). Does not allocate after setup().
  bool set_rate_limits(const RateLimits& rates) override;
  /// The rate limits of the problems it solves.
  const RateLimits& rate_limits() const { return rates_; }

  /// Solves from the dynamics rows: every feasible point has them active, and an equality
  /// entering the active set at the start costs its Gram column only, not an iteration each
  /// (with its solve for the constraint values). Does not allocate.
  Status solve() override;
  Status solve(const ActiveSet& warm) override;
  const StageSolution& solution() const override { return solution_; }

  /// The sparse solver (its result carries the multipliers of the multiple-shooting QP).
  const cholmod::Solver& sparse_solver() const { return solver_; }
  /// The multiple-shooting QP of the last setup/update.
  const cholmod::Qp& sparse_qp() const { return sparse_; }

 private:
  /// The rate limits on the lifted inputs (u, σ): the slacks are not limited.
  void lift_rates(Index nu);

  /// Whether `hard` is valid and has the sizes of setup(), so that its multiple-shooting data
  /// can be written in place. Does not allocate.
  bool fits(const StageQp& hard) const;

  Status finish(Status status);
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
