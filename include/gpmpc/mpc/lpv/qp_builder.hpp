/// \file
/// The QP (27) of iterated LPV-MPC at a frozen scheduling: the dynamics linearised along it
/// (23), the tracking cost (25), and the chance constraints tightened with its covariances
/// (26).
#pragma once

#include <vector>

#include "gpmpc/mpc/lpv/scheduling.hpp"
#include "gpmpc/mpc/problem.hpp"
#include "gpmpc/qp/stage_qp.hpp"

namespace gpmpc {

/// Which model the QP's dynamics (23) linearise.
enum class QpDynamics {
  gp_model,       ///< f + Bd·g: the GP's mean in c(p), and its gradient in A(p) where used.
  nominal_model,  ///< f alone (the nominal model's LTI-MPC of ColdStart::nominal_plan).
};

/// What LpvQpBuilder::build() wrote.
struct LpvQpBuild {
  /// Every entry of A, B, c and the cost's linear term is finite. A scheduling far outside
  /// the model's scale can overflow the linearisation; such a QP is not for a solver.
  bool finite = true;
  /// A or B differ from the QP's previous ones (the solver must refactorise).
  bool dynamics_changed = false;
};

/// Builds the QP (27) of Algorithm 1 from a scheduling p: with p frozen the mean dynamics are
/// affine, μx(i+1) = A(p(i)) [μx(i); μu(i)] + c(p(i)) (23), with
///   LPV-EM (14):     A = ∂f/∂w (+ Bd ∂μEM/∂w with em_mean_gradient), c = f(p) − A·p + Bd μEM(p),
///   LPV-Taylor (13): A = ∂f/∂w + Bd ∂μGP/∂w,  c = f(p) + Bd μGP(p) − A·p;
/// the cost is (20) without its trace terms (25), and the chance constraints are (21) with
/// Σx taken from p (26). Axis-aligned rows become bounds of the stage QP, the others general
/// rows (soft state rows are all general rows). Does not allocate after construction.
class LpvQpBuilder {
 public:
  /// \param problem kept by reference (must outlive the builder).
  /// \param method  LPV-EM (exact) or LPV-Taylor (taylor); mean equivalence as EM.
  /// \param em_mean_gradient LPV-EM: add ∂μEM/∂w to A (LpvSettings::em_mean_gradient).
  LpvQpBuilder(const MpcProblem& problem, MomentMethod method, bool em_mean_gradient);

  /// The QP with its fixed structure: the Hessians of (25) and the constraint rows with their
  /// soft weights. build() writes the rest.
  qp::StageQp make_qp() const;

  /// Writes (23), (25) and (26) at the scheduling p, from the measured state x0 and the
  /// reference (ny × Np), into `qp` (from make_qp()).
  LpvQpBuild build(const Scheduling& p, const Eigen::Ref<const VectorXd>& x0,
                   const Eigen::Ref<const MatrixXd>& reference, qp::StageQp& qp,
                   QpDynamics dynamics = QpDynamics::gp_model);

  /// Size Np + 1; entry i: a tightened row of stage i had its back-off capped in the last
  /// build() (ChanceConstraint::backoff_cap), so its chance level is not attained.
  const std::vector<bool>& chance_level_capped() const { return capped_; }

 private:
  void linearize_dynamics(const Scheduling& p, QpDynamics dynamics, qp::StageQp& qp,
                          LpvQpBuild& build);
  void set_tracking_cost(const Eigen::Ref<const MatrixXd>& reference, qp::StageQp& qp) const;
  void tighten_constraints(const Scheduling& p, qp::StageQp& qp);
  // Each returns whether a back-off of stage i was capped.
  bool tighten_input_constraints(const MatrixXd& state_cov, qp::Stage& stage);
  bool tighten_state_constraints(const MatrixXd& state_cov, VectorXd& x_lower, VectorXd& x_upper,
                                 VectorXd& upper, Index offset) const;

  const MpcProblem* problem_;
  bool gp_gradient_;  // ∂μ/∂w joins A (LPV-Taylor, or LPV-EM with em_mean_gradient)
  const ChanceConstraint* input_constraints_;  // nullptr if none
  const ChanceConstraint* state_constraints_;
  std::vector<Index> input_rows_general_, state_rows_general_;  // non-box polytope rows
  MatrixXd cost_gain_;                                          // −2CᵀQ
  MatrixXd a_full_, gp_jacobian_, k_sigma_, input_cov_;
  std::vector<bool> capped_;
};

}  // namespace gpmpc
