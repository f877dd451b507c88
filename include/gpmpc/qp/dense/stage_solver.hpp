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
  void setup(const StageQp& problem, const Settings& settings = {}) override {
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
  /// As StageQpSolver::set_rate_limits(): before setup() any limits (setup() validates them),
  /// after it values with the rows of setup()'s, which the next update() takes. Does not
  /// allocate after setup().
  bool set_rate_limits(const RateLimits& rates) override {
    if (!take_rate_limits(rates, set_up_, rates_, lifted_rates_)) return false;
    return !set_up_ || condenser_.set_rate_values(lifted_rates_);
  }
  /// The rate limits of the problems it solves.
  const RateLimits& rate_limits() const { return rates_; }
  void update(const StageQp& problem, Change what) override {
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
  Status solve() override { return finish(fits() ? solver_.solve() : refused()); }
  Status solve(const ActiveSet& warm) override {
    return finish(fits() ? solver_.solve(warm) : refused());
  }
  const StageSolution& solution() const override { return solution_; }

  /// The condensed problem of the last setup/update (e.g. to write it to a QP file); with soft
  /// rows, that of the lifted problem (variables: the inputs and slacks of every stage).
  const dense::Qp& condensed() const { return dense_; }
  /// The dense solver (its result carries the condensed multipliers).
  const dense::Solver& dense_solver() const { return solver_; }

 private:
  bool fits() const { return matrices_fit_ && vectors_fit_; }

  // A solve of data of another structure: not run, the solution keeps its values.
  Status refused() {
    solution_.status = Status::invalid_data;
    solution_.iterations = 0;
    return Status::invalid_data;
  }

  Status finish(Status status) {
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
