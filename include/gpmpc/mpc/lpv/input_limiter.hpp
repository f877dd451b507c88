/// \file
/// The limits of the input LPV-MPC applies: the input box and the input-rate limits
/// |u(k) − u(k−1)| ≤ δ against the input applied last.
#pragma once

#include <vector>

#include "gpmpc/mpc/problem.hpp"
#include "gpmpc/qp/rate_limits.hpp"
#include "gpmpc/qp/stage_solver.hpp"

namespace gpmpc {

/// The input box implied by the axis-aligned rows of the problem's input constraints, and its
/// input-rate limits (MpcProblem::set_input_rate_limits()) with the input applied last,
/// u(k−1): they are rows of the QP on μu (the first move's relative to u(k−1), free while
/// u(k−1) is unknown), terms of the merit's penalty, and a projection of the applied input.
/// Does not allocate after construction.
class InputLimiter {
 public:
  /// Reads the box and the rate limits of `problem` (not kept) and sizes the workspace.
  explicit InputLimiter(const MpcProblem& problem);

  /// The box [lower(), upper()] (±∞ where no axis-aligned input row bounds a side).
  const VectorXd& lower() const { return lower_; }
  const VectorXd& upper() const { return upper_; }  ///< See lower().
  /// Clips every column of `plan` (nu × Np, or one input) into the box.
  void clip(Eigen::Ref<MatrixXd> plan) const;

  /// Hands the rate rows (none without limits) to the solver at setup: false if it does not
  /// take them (qp::RiccatiSolver takes no rows across stages).
  bool attach(qp::StageQpSolver& solver) const { return solver.set_rate_limits(rates_); }
  /// Hands the solver this step's u(k−1) for the first move's rows. Does not allocate.
  void update(qp::StageQpSolver& solver);

  /// Sets u(k−1). \throws std::invalid_argument on a wrong size or a non-finite entry.
  void set_previous_input(const Eigen::Ref<const VectorXd>& input);
  /// Forgets u(k−1): the next first move is free.
  void forget_previous_input() { knows_previous_input_ = false; }

  /// Σ_i Σ_c max(0, |μu(i)[c] − μu(i−1)[c]| − δ[c]) over a plan's inputs, with μu(−1) =
  /// u(k−1) when it is known: the ℓ1 violation of the rate limits (0 without limits).
  double rate_violation(const std::vector<VectorXd>& inputs) const;

  /// Projects the applied input componentwise into [u(k−1) − δ, u(k−1) + δ] (when u(k−1) is
  /// known), then into the box, and records it as u(k−1). The box wins where the two do not
  /// intersect (a u(k−1) set outside the box farther than δ), being physical.
  void limit(VectorXd& input);

 private:
  VectorXd lower_, upper_;
  qp::RateLimits rates_;  // empty without limits; u_previous = u(k−1) when known
  bool knows_previous_input_ = false;
};

}  // namespace gpmpc
