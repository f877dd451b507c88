/// \file
/// The GP-MPC problem: expected tracking cost (20) and tightened chance constraints (21).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <optional>
#include <stdexcept>
#include <string>

#include "gpmpc/model/propagation.hpp"
#include "gpmpc/mpc/chance_constraints.hpp"

namespace gpmpc {

/// Weights, constraints and options of the GP-MPC problem over a horizon Np (docs/method.md §5):
///   J = Σ_{i=1..Np} ‖r(i) − Cμx(i)‖²_Q + Σ_{i=0..Np−1} ‖μu(i)‖²_R
///     + Σ_{i=1..Np} Tr(Q C Σx(i) Cᵀ) + Σ_{i=0..Np−1} Tr(R K Σx(i) Kᵀ)          (20)
/// (the trace terms switchable), subject to the polytopic chance constraints on x(i),
/// i = 1..Np, and on u(i), i = 0..Np−1, tightened as in (21).
class MpcProblem {
 public:
  /// \param system kept by reference. Q defaults to I (ny), R to I (nu); no constraints.
  /// \param horizon Np ≥ 1.
  MpcProblem(const GpSystem& system, Index horizon) : system_(&system), horizon_(horizon) {
    if (horizon < 1) throw std::invalid_argument("MpcProblem: horizon must be >= 1");
    q_ = MatrixXd::Identity(system.output_dim(), system.output_dim());
    r_ = MatrixXd::Identity(system.input_dim(), system.input_dim());
  }

  /// Q (ny × ny, symmetric PSD) and R (nu × nu, symmetric positive definite).
  MpcProblem& set_weights(MatrixXd q, MatrixXd r) {
    check_weight("Q", q, system_->output_dim(), /*definite=*/false);
    check_weight("R", r, system_->input_dim(), /*definite=*/true);
    q_ = std::move(q);
    r_ = std::move(r);
    return *this;
  }
  /// Whether the cost includes the variance trace terms of (20) (default: yes).
  MpcProblem& set_variance_cost(bool include) {
    variance_cost_ = include;
    return *this;
  }
  /// P(Sx x(i) ≤ sx) ≥ probability for i = 1..Np.
  MpcProblem& set_state_constraints(Polytope polytope, double probability) {
    state_ = ChanceConstraint(std::move(polytope), probability, system_->state_dim(),
                              "state constraints");
    state_penalty_.reset();
    return *this;
  }
  /// The state constraints as soft constraints (exact penalty, docs/mpc.md): each row j of
  /// stage i = 1..Np may be violated by a slack σ_j(i) ≥ 0 that costs ρ1_j σ + ½ρ2_j σ² in (20).
  /// \throws std::invalid_argument if the penalty does not have one weight pair per row.
  MpcProblem& set_state_constraints(Polytope polytope, double probability, SoftPenalty penalty) {
    set_state_constraints(std::move(polytope), probability);
    penalty.validate(state_->rows(), "state constraints");
    state_penalty_ = std::move(penalty);
    return *this;
  }
  /// P(Su u(i) ≤ su) ≥ probability for i = 0..Np−1, with u(i) = μu(i) − K(x(i) − μx(i)).
  MpcProblem& set_input_constraints(Polytope polytope, double probability) {
    input_ = ChanceConstraint(std::move(polytope), probability, system_->input_dim(),
                              "input constraints");
    return *this;
  }

  /// Input-rate limits |μu(i+1)[c] − μu(i)[c]| ≤ δ[c], i = 0..Np−2, on the planned mean
  /// inputs, and on the first move |μu(0)[c] − u(k−1)[c]| ≤ δ[c] relative to the input applied
  /// at the previous control step (LpvMpc keeps it; the first step after a reset is free).
  /// Since u(k) = μu(0) at the measured state, every applied change |u(k) − u(k−1)| ≤ δ holds
  /// exactly. The predicted realised inputs u(i) = μu(i) − K(x(i) − μx(i)), i ≥ 1, are not
  /// limited: the ancillary feedback moves them as it moves them around the input chance
  /// constraints, and the limits are not tightened (no back-off for K Σx Kᵀ).
  /// \param delta nu entries δ[c] ≥ 0 in the input's units per control step; +∞: component c is
  ///        not limited (all +∞: no limits).
  /// \throws std::invalid_argument on a wrong size, a negative or NaN entry.
  MpcProblem& set_input_rate_limits(VectorXd delta) {
    const Index nu = system_->input_dim();
    if (delta.size() != nu)
      throw std::invalid_argument("MpcProblem: input rate limits must have size nu = " +
                                  std::to_string(nu) + ", got " + std::to_string(delta.size()));
    for (Index c = 0; c < nu; ++c)
      if (!(delta[c] >= 0))
        throw std::invalid_argument("MpcProblem: input rate limit " + std::to_string(c) +
                                    " must be >= 0 (+infinity: unlimited), got " +
                                    std::to_string(delta[c]));
    rate_limits_ = std::move(delta);
    return *this;
  }

  const GpSystem& system() const { return *system_; }  ///< The system of the constructor.
  Index horizon() const { return horizon_; }           ///< Np
  const MatrixXd& state_weight() const { return q_; }  ///< Q
  const MatrixXd& input_weight() const { return r_; }  ///< R
  /// Whether the cost (20) includes the trace terms of the state covariances.
  bool variance_cost() const { return variance_cost_; }
  /// The chance constraints on x(i), i = 1..Np, if any.
  const std::optional<ChanceConstraint>& state_constraints() const { return state_; }
  /// The chance constraints on u(i), i = 0..Np−1, if any.
  const std::optional<ChanceConstraint>& input_constraints() const { return input_; }
  /// The exact-penalty weights of soft state constraints; empty when they are hard.
  const std::optional<SoftPenalty>& state_penalty() const { return state_penalty_; }
  /// δ of set_input_rate_limits() (nu), or empty when none was set.
  const VectorXd& input_rate_limits() const { return rate_limits_; }
  /// Whether some input component is rate-limited (a finite δ).
  bool has_input_rate_limits() const { return rate_limits_.array().isFinite().any(); }

  /// Checks a reference r(1..Np) (ny × Np, column i−1 = r(i)).
  /// \throws std::invalid_argument on a wrong size or a NaN/Inf entry.
  void validate_reference(const Eigen::Ref<const MatrixXd>& reference) const {
    if (reference.rows() != system_->output_dim() || reference.cols() != horizon_)
      throw std::invalid_argument("reference must be " + std::to_string(system_->output_dim()) +
                                  " x " + std::to_string(horizon_) + ", got " +
                                  std::to_string(reference.rows()) + " x " +
                                  std::to_string(reference.cols()));
    if (!reference.allFinite()) throw std::invalid_argument("reference contains NaN or Inf");
  }

  /// The cost (20) of a propagated trajectory against `reference` (ny × Np, column i−1 = r(i)).
  double cost(const Trajectory& t, const Eigen::Ref<const MatrixXd>& reference) const {
    const MatrixXd& c = system_->output_matrix();
    const MatrixXd& k = system_->feedback_gain();
    double j = 0;
    for (Index i = 1; i <= horizon_; ++i) {
      const VectorXd e = reference.col(i - 1) - c * t.state_mean[std::size_t(i)];
      j += e.dot(q_ * e);
      if (variance_cost_) j += (q_ * c * t.state_cov[std::size_t(i)] * c.transpose()).trace();
    }
    for (Index i = 0; i < horizon_; ++i) {
      const VectorXd& u = t.input_mean[std::size_t(i)];
      j += u.dot(r_ * u);
      if (variance_cost_) j += (r_ * k * t.state_cov[std::size_t(i)] * k.transpose()).trace();
    }
    return j;
  }

 private:
  static void check_weight(const std::string& name, const MatrixXd& w, Index n, bool definite) {
    if (w.rows() != n || w.cols() != n)
      throw std::invalid_argument(name + " must be " + std::to_string(n) + " x " +
                                  std::to_string(n) + ", got " + std::to_string(w.rows()) + " x " +
                                  std::to_string(w.cols()));
    if (!w.allFinite()) throw std::invalid_argument(name + " contains NaN or Inf");
    if ((w - w.transpose()).cwiseAbs().maxCoeff() > 1e-12 * std::max(1.0, w.cwiseAbs().maxCoeff()))
      throw std::invalid_argument(name + " is not symmetric");
    const double min_eig =
        Eigen::SelfAdjointEigenSolver<MatrixXd>(w, Eigen::EigenvaluesOnly).eigenvalues().minCoeff();
    const double tol = 1e-12 * std::max(1.0, w.cwiseAbs().maxCoeff());
    if (definite ? !(min_eig > tol) : min_eig < -tol)
      throw std::invalid_argument(
          name + (definite ? " is not positive definite" : " is not positive semi-definite") +
          " (smallest eigenvalue " + std::to_string(min_eig) + ")");
  }

  const GpSystem* system_;
  Index horizon_;
  MatrixXd q_, r_;
  bool variance_cost_ = true;
  std::optional<ChanceConstraint> state_, input_;
  std::optional<SoftPenalty> state_penalty_;
  VectorXd rate_limits_;
};

}  // namespace gpmpc
