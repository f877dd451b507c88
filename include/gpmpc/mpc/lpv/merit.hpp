/// \file
/// The merit of a plan in iterated LPV-MPC: the cost (20) of its simulation plus an exact ℓ1
/// penalty of its violations of the tightened constraints (21) and the input-rate limits.
#pragma once

#include "gpmpc/model/propagation.hpp"
#include "gpmpc/mpc/lpv/input_limiter.hpp"
#include "gpmpc/mpc/problem.hpp"

namespace gpmpc {

/// merit = (20) of the simulation (12) of a plan + ρ · (the ℓ1 violation of the tightened
/// constraints (21) over stages and rows + that of the input-rate limits), what the line search
/// of Algorithm 1 decreases and what picks the plan a step applies. Does not allocate after
/// construction.
class LpvMerit {
 public:
  /// \param problem kept by reference (must outlive the merit).
  /// \param constraint_penalty ρ ≥ 0, in the cost's units per unit of violation
  ///        (LpvSettings::constraint_penalty).
  LpvMerit(const MpcProblem& problem, double constraint_penalty);

  /// The merit of `simulation` against the reference (ny × Np); +∞ if it is not finite.
  double operator()(const Trajectory& simulation, const Eigen::Ref<const MatrixXd>& reference,
                    const InputLimiter& limits);

  /// (20): E‖r − Cx‖²_Q + E‖u‖²_R with u = μu − K(x − μx), the traces where the problem
  /// has them (MpcProblem::variance_cost()).
  double tracking_cost(const Trajectory& simulation, const Eigen::Ref<const MatrixXd>& reference);
  /// The ℓ1 violation of the tightened constraints (21) by the simulation.
  double constraint_violation(const Trajectory& simulation);

 private:
  const MpcProblem* problem_;
  double constraint_penalty_;
  MatrixXd output_weight_, input_weight_;  // CᵀQC and KᵀRK: the trace terms of (20)
  VectorXd output_error_, weighted_error_, weighted_input_;
  MatrixXd k_sigma_, input_cov_;
};

}  // namespace gpmpc
