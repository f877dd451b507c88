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
  void setup(const StageQp& qp, const Settings& settings = {}) override;
  void update(const StageQp& qp, Change what) override;
  Status solve() override;
  Status solve(const ActiveSet& warm) override;
  const StageSolution& solution() const override { return solution_; }

  /// The sparse solver (its result carries the multipliers).
  const sparse::Solver& sparse_solver() const { return solver_; }

 private:
  Status finish(Status status);

  SoftLifting lifting_;
  sparse::Solver solver_;
  StageSolution solution_;
};

}  // namespace gpmpc::qp
