/// \file
/// The NMPC problem (22) as a nonlinear program in the mean inputs, with exact first
/// derivatives through the same templated propagation the fast path runs. The AD
/// instantiations of that propagation are compiled once, in src/mpc/nlp.cpp: a file that
/// includes this header does not instantiate them.
#pragma once

#include <memory>
#include <vector>

#include "gpmpc/mpc/problem.hpp"

namespace gpmpc {

/// How GpMpcNlp differentiates a stage with respect to vech Σx (see the class comment).
enum class CovarianceDerivatives {
  closed_form,  ///< Mean equivalence, Taylor: the stage is linear in Σx.
  jet,          ///< Exact moments, nx(nx+1)/2 ≤ kMaxJetVariables.
  wide_jet,     ///< Exact moments, nx(nx+1)/2 ≤ kMaxWideJetVariables.
  autodiff,     ///< Exact moments, larger: the allocating AutoDiff.
};

/// NMPC (22) by single shooting: variables U = (μu(0), …, μu(Np−1)) ∈ R^{Np·nu}; cost (20);
/// constraints g(U) ≤ g_upper with one row per polytope row and stage:
///   state rows, stage i = 1..Np:    Sᵀ_j μx(i) + φx sqrt(Sᵀ_j Σx(i) S_j)       ≤ s_j,
///   input rows, stage i = 0..Np−1:  Sᵀ_j μu(i) + φu sqrt(Sᵀ_j K Σx(i) Kᵀ S_j)  ≤ s_j  (21),
/// each back-off capped at ChanceConstraint::backoff_cap(j) as in the LPV-MPC. Soft state
/// constraints get their slacks in the Ipopt program (NmpcController), not here: g is the
/// same.
///
/// Derivatives: every stage map (μx, Σx, μu) → (μx+, Σx+) of (12) is differentiated by
/// forward-mode AD through the same PropagatorTpl, in two column blocks: the mean block
/// (μx, μu), nx + nu ≤ kMaxJetVariables variables, in Jet, and the covariance block vech Σx,
/// nx(nx+1)/2 variables, in the smallest AD scalar that holds them: Jet, WideJet
/// (≤ kMaxWideJetVariables; both store derivatives inline and do not allocate per operation)
/// or the allocating AutoDiff. Forward mode costs the seeded directions times the operations
/// that depend on them, and the GP at μw̃ (its mean, gradient and variance, O(N²) per output)
/// depends on the mean block only: seeded separately, the covariance block passes it as
/// constants, so the N × N operations carry nx + nu derivatives, not nx + nx(nx+1)/2 + nu.
/// For mean equivalence and Taylor the stage is
/// linear in Σx at fixed (μx, μu) — μx+ does not depend on Σx, and
/// Σx+ = M Σx Mᵀ + Bd diag(σ²) Bdᵀ + Σv with M = (Af + Bd Gᵀ S) T, T = [I; −K], G = Jᵀ (0 for
/// mean equivalence) — so the covariance block is taken in closed form from the propagated
/// trajectory, without AD. The stage Jacobians are chained by forward
/// sensitivities along the horizon. Σx enters as its lower triangle, column by column
/// ("vech"), each entry standing for itself and its mirror image.
class GpMpcNlp {
 public:
  /// \param problem kept by reference (must outlive the NLP).
  /// \param method  the moments of the propagation: exact (NL-EM) or taylor (NL-Taylor).
  GpMpcNlp(const MpcProblem& problem, MomentMethod method);
  ~GpMpcNlp();
  GpMpcNlp(GpMpcNlp&&) noexcept;             ///< Moves the NLP.
  GpMpcNlp& operator=(GpMpcNlp&&) noexcept;  ///< Moves the NLP.

  /// Number of variables Np·nu, the mean inputs.
  Index num_variables() const { return np_ * nu_; }
  /// The variables of one stage map, nx + nx(nx+1)/2 + nu.
  Index stage_variables() const { return ns_ + nu_; }
  /// How the stage derivatives with respect to vech Σx are computed (see the class comment).
  CovarianceDerivatives covariance_derivatives() const;
  /// Number of constraints: the tightened state and input rows of every stage.
  Index num_constraints() const { return np_ * (state_rows_ + input_rows_); }
  MomentMethod method() const { return method_; }          ///< The moments of the propagation.
  const MpcProblem& problem() const { return *problem_; }  ///< The problem of the constructor.

  /// The measured state x(k) and the reference r(k+1..k+Np) (ny × Np).
  /// \throws std::invalid_argument on wrong sizes or non-finite entries.
  void set_data(const Eigen::Ref<const VectorXd>& x0, const Eigen::Ref<const MatrixXd>& reference);

  /// Upper bounds s_j of g, in the row order of evaluate() (+∞ rows allowed).
  VectorXd constraint_upper_bounds() const;

  /// Row order of g: for i = 0..Np−1, the state rows of stage i+1, then the input rows of
  /// stage i. Returns the propagation status; only on success are the outputs written.
  /// \param u          U, size Np·nu (block i = μu(i)).
  /// \param cost       (20).
  /// \param gradient   ∂cost/∂U (optional, size Np·nu).
  /// \param g          constraint values (optional, size num_constraints()).
  /// \param jacobian   ∂g/∂U (optional, num_constraints() × Np·nu, dense).
  /// \throws std::invalid_argument if U has the wrong size.
  PropagationStatus evaluate(const Eigen::Ref<const VectorXd>& u, double& cost,
                             VectorXd* gradient = nullptr, VectorXd* g = nullptr,
                             MatrixXd* jacobian = nullptr);

  /// The propagated trajectory of the last evaluate().
  const Trajectory& trajectory() const { return trajectory_; }

  /// The Gauss–Newton Hessian of the cost (20) at the point of the last evaluate() that
  /// computed derivatives: H = 2 Σ_{i=1..Np} P_iᵀ CᵀQC P_i + 2 blkdiag(R, …, R), with
  /// P_i = ∂μx(i)/∂U. It keeps the curvature of the tracking and input terms and drops the
  /// second derivatives of the model and of the trace terms, so it is positive definite
  /// (R ≻ 0) and exact when the mean dynamics are linear in U. `h` is resized to Np·nu square.
  void gauss_newton_hessian(MatrixXd& h) const;

 private:
  struct StageDerivatives;  // the AD stage propagators (nlp.cpp)

  Index vech_index(Index a, Index b) const {  // a ≥ b: column-major lower triangle
    return b * nx_ - b * (b - 1) / 2 + (a - b);
  }
  PropagationStatus sensitivities();
  template <typename Differentiator>
  PropagationStatus stage_block(Differentiator& d, Index i, bool mean_block);
  PropagationStatus linear_covariance_block(Index i);
  template <typename AD>
  void block_gradient(const AD& v, Index row, bool mean_block);
  Eigen::RowVectorXd trace_gradient(const MatrixXd& m) const;
  void cost_gradient(VectorXd& grad) const;
  double tightened_row(const Eigen::Ref<const Eigen::RowVectorXd>& t, const MatrixXd& sigma,
                       double factor, double cap, Eigen::RowVectorXd* dsig) const;
  void constraints(VectorXd* g, MatrixXd* jac) const;

  const MpcProblem* problem_;
  MomentMethod method_;
  Propagator propagator_;
  Index nx_ = 0, nu_ = 0, np_ = 0, nsig_ = 0, ns_ = 0, state_rows_ = 0, input_rows_ = 0;
  Trajectory trajectory_;
  MatrixXd inputs_, reference_;
  VectorXd x0_;
  std::unique_ptr<StageDerivatives> stage_derivatives_;
  MatrixXd transform_, map_w_, covariance_map_;  // closed form: T, Af + Bd Gᵀ S, M
  std::vector<MatrixXd> sensitivity_;
  MatrixXd stage_jacobian_;
};

}  // namespace gpmpc
