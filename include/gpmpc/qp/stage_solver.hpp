/// \file
/// The solver interface of gpmpc on stage-structured QPs (what the MPC layer calls). Its two
/// implementations mirror each other: CondensingSolver (qp/dense/stage_solver.hpp: condensing
/// + the dense dual active set) and RiccatiSolver (qp/sparse/stage_solver.hpp: the
/// Riccati-based dual active set on the stage form), so the MPC layer, the tests and the
/// benchmarks can swap them.
///
/// Active-set indexing shared by all implementations (so warm starts can be exchanged):
/// `bounds` = the input bounds, stage-major (index i·nu + k is u_i[k]); `rows` = the
/// polytopic rows and the finite state bounds in the order documented in qp/condensing.hpp.
#pragma once

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/rate_limits.hpp"
#include "gpmpc/qp/stage_qp.hpp"

namespace gpmpc::qp {

/// Solution of a stage-structured QP, in stage terms.
struct StageSolution {
  /// How the last solve ended.
  Status status = Status::not_set_up;
  VectorXd u;              ///< Np·nu, inputs u₀ … u_{Np−1} stacked.
  MatrixXd x;              ///< nx × (Np+1), the predicted states x₀ … x_N (the QP's μ̂x).
  double objective = 0.0;  ///< Stage-wise cost (eq. (25) form) at (u, x).
  int iterations = 0;      ///< Solver iterations of the last solve.
  /// Active set in the shared indexing above; with soft rows, in the indexing of the lifted
  /// problem (qp/soft_lifting.hpp), which a warm start of the same solver takes back.
  ActiveSet active;
  /// The slacks of the soft rows (SoftLifting::recover() order; empty without soft rows).
  VectorXd slack;
  double max_slack = 0.0;  ///< The largest slack (0 without soft rows).
};

/// Interface of a QP solver on the stage-structured form. Soft rows (qp/stage_qp.hpp) are
/// solved as their exact-penalty problem (qp/soft_lifting.hpp): the solution carries u and x of
/// that problem and the slacks.
class StageQpSolver {
 public:
  virtual ~StageQpSolver() = default;
  /// Validates, sizes every workspace and takes all data. Allocates.
  /// \throws std::invalid_argument naming the stage and field.
  virtual void setup(const StageQp& qp, const Settings& settings = {}) = 0;
  /// Takes new data of the same structure. Never throws after setup: data it cannot take
  /// (another structure, a NaN) or a Hessian that is not positive definite come back as the
  /// status of the next solve (invalid_data, not_convex). Change::vectors must not allocate.
  virtual void update(const StageQp& qp, Change what) = 0;
  /// Solves from an empty active set. Does not allocate.
  virtual Status solve() = 0;
  /// Solves warm-started from an active set (e.g. solution().active of the previous solve).
  virtual Status solve(const ActiveSet& warm) = 0;
  /// The last solution.
  virtual const StageSolution& solution() const = 0;
  /// Input-rate limits on the problems it solves, rows that couple stages (qp/rate_limits.hpp).
  /// Before setup() any limits (setup() validates them); after it, new values with the rows of
  /// setup()'s (same_rate_rows()), which the next update() takes, without allocating. Returns
  /// false and keeps its limits if it cannot take these: the Riccati recursion solves rows
  /// within a stage only, so RiccatiSolver takes no limits (limits_any() false) and nothing
  /// else; CondensingSolver (rows on the condensed inputs) and MultipleShootingSolver
  /// (qp/cholmod/stage_solver.hpp) take them. Does not throw.
  virtual bool set_rate_limits(const RateLimits& rates) { return !limits_any(rates); }
};

}  // namespace gpmpc::qp
