/// \file
/// CondensingSolver: the StageQpSolver that condenses the stage QP (qp/condensing.hpp) and
/// solves it with the dense dual active set (qp/dense/solver.hpp). Its sparse mirror is
/// RiccatiSolver (qp/sparse/stage_solver.hpp).
#pragma once

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/condensing.hpp"
#include "gpmpc/qp/dense/model.hpp"
#include "gpmpc/qp/dense/results.hpp"
#include "gpmpc/qp/dense/solver.hpp"
#include "gpmpc/qp/rate_limits.hpp"
#include "gpmpc/qp/soft_lifting.hpp"
#include "gpmpc/qp/stage_qp.hpp"
#include "gpmpc/qp/stage_solver.hpp"

namespace gpmpc::qp {

/// Dense implementation: condense, then the dual active-set solver (soft rows through
/// SoftLifting). Change::vectors costs the vector re-condensing and one Cholesky solve;
/// Change::all re-condenses H and A and refactorises in the storage of setup(). Neither
/// allocates. Like every solver in qp/, it keeps a copy of the data it takes.
///
/// Input-rate limits (set_rate_limits()) are rows on U in the condensed problem, after its
/// other rows (qp/condensing.hpp), so its active set's `rows` end with them; the slacks of soft
/// rows are not limited.
class CondensingSolver final : public StageQpSolver {
 public:
  void setup(const StageQp& problem, const Settings& settings = {}) override;
  /// As StageQpSolver::set_rate_limits(): before setup() any limits (setup() validates them),
  /// after it values with the rows of setup()'s, which the next update() takes. Does not
  /// allocate after setup().
  bool set_rate_limits(const RateLimits& rates) override;
  /// The rate limits of the problems it solves.
  const RateLimits& rate_limits() const { return rates_; }
  void update(const StageQp& problem, Change what) override;
  Status solve() override;
  Status solve(const ActiveSet& warm) override;
  const StageSolution& solution() const override { return solution_; }

  /// The condensed problem of the last setup/update (e.g. to write it to a QP file); with soft
  /// rows, that of the lifted problem (variables: the inputs and slacks of every stage).
  const dense::Qp& condensed() const { return dense_; }
  /// The dense solver (its result carries the condensed multipliers).
  const dense::Solver& dense_solver() const { return solver_; }

 private:
  bool fits() const { return matrices_fit_ && vectors_fit_; }

  // A solve of data of another structure: not run, the solution keeps its values.
  Status refused();

  Status finish(Status status);

  RateLimits rates_, lifted_rates_;  ///< as set, and on the lifted inputs (u, σ)
  bool set_up_ = false;              ///< setup() fixed the rate rows
  SoftLifting lifting_;
  Condenser condenser_;
  dense::Qp dense_;
  dense::Solver solver_;
  StageQp problem_;  ///< copy of the data of the last setup/update taken (without soft rows)
  bool matrices_fit_ = true;  ///< the last Change::all update's structure fitted setup()
  bool vectors_fit_ = true;   ///< the last update's structure fitted setup()
  StageSolution solution_;
};

}  // namespace gpmpc::qp
