/// \file
/// Mean–variance propagation of the GP-augmented model along a horizon, eq. (11)–(14).
#pragma once

#include <Eigen/Cholesky>
#include <optional>
#include <vector>

#include "gpmpc/model/gp_system.hpp"
#include "gpmpc/moments/evaluator.hpp"

namespace gpmpc {

/// Outcome of a propagation.
enum class PropagationStatus {
  success,
  input_not_finite,     ///< x(0) or an input holds NaN or Inf.
  moments_failed,       ///< The GP moments were rejected at `failed_stage` (see moment_status).
  state_not_finite,     ///< A propagated mean or covariance overflowed.
  covariance_not_psd,   ///< Σx(i+1) came out indefinite beyond rounding at `failed_stage`.
};

inline const char* to_string(PropagationStatus s) {
  switch (s) {
    case PropagationStatus::success: return "success";
    case PropagationStatus::input_not_finite: return "initial state or input is not finite";
    case PropagationStatus::moments_failed: return "GP moments failed";
    case PropagationStatus::state_not_finite: return "propagated state is not finite";
    case PropagationStatus::covariance_not_psd: return "propagated covariance is not PSD";
  }
  return "unknown status";
}

/// The propagated Gaussian states x(i) ~ N(μx(i), Σx(i)), i = 0..Np, under the inputs
/// u(i) = μu(i) − K(x(i) − μx(i)), with what each stage used: the GP moments at w̃(i) and the
/// linearisation of f at (μx(i), μu(i)). Sized once by Propagator::make_trajectory().
struct Trajectory {
  std::vector<VectorXd> state_mean;  ///< μx(i), i = 0..Np (nx each).
  std::vector<MatrixXd> state_cov;   ///< Σx(i), i = 0..Np (nx × nx each).
  std::vector<VectorXd> input_mean;  ///< μu(i), i = 0..Np−1 (nu each).
  std::vector<Moments> gp;           ///< μz, Σz, Cov(w̃, z) at stage i = 0..Np−1.
  std::vector<MatrixXd> jacobian;    ///< [∂f/∂x ∂f/∂u] at (μx(i), μu(i)), nx × (nx + nu).
  std::vector<VectorXd> nominal;     ///< f(μx(i), μu(i)).
  Index horizon() const { return static_cast<Index>(input_mean.size()); }  ///< Np
  PropagationStatus status = PropagationStatus::success;
  Index failed_stage = -1;                          ///< Stage of a failure, else −1.
  MomentStatus moment_status = MomentStatus::success;  ///< Set with moments_failed.
};

/// Propagates (12): μx+ = f(μx, μu) + Bd μz,
/// Σx+ = [Af Bd] [Σw Σwz; Σwzᵀ Σz] [Af Bd]ᵀ + Σv, with Af = [∂f/∂x ∂f/∂u](μx, μu),
/// Σw = [I; −K] Σx [I; −K]ᵀ (18), and (μz, Σz, Σwz = Cov(w, z)) the GP moments at
/// w̃ = S·w by the chosen method: mean-equivalent, Taylor (13) or exact (14).
/// Cov(w, z) = Σw Sᵀ G, where G is the evaluator's cross_gain (Cov(w̃, z) = Σw̃ G).
///
/// Setup sizes everything; propagate() does not allocate and returns a status.
class Propagator {
 public:
  /// \param system  kept by reference (must outlive the propagator).
  /// \param horizon Np ≥ 1.
  Propagator(const GpSystem& system, Index horizon) : system_(&system), horizon_(horizon),
        linearization_(system.nominal()) {
    if (horizon < 1) throw std::invalid_argument("Propagator: horizon must be >= 1");
    const Index nx = system.state_dim(), nu = system.input_dim(), nw = nx + nu;
    if (system.has_gp()) {
      evaluator_.emplace(system.gp(), system.gp_noise());
      const Index d = system.gp_input_dim(), nz = system.gp_output_dim();
      gp_mean_.setZero(d);
      gp_cov_.setZero(d, d);
      cov_wz_.setZero(nw, nz);
      cov_ws_t_.setZero(nw, d);
      bd_t_.setZero(nz, nx);
      af_cov_wz_.setZero(nx, nz);
    }
    w_mean_.setZero(nw);
    transform_.setZero(nw, nx);
    transform_.topRows(nx).setIdentity();
    transform_.bottomRows(nu) = -system.feedback_gain();
    cov_w_.setZero(nw, nw);
    tmp_w_x_.setZero(nw, nx);
    tmp_x_w_.setZero(nx, nw);
    x_.setZero(nx);
    u_.setZero(nu);
    ldlt_ = Eigen::LDLT<MatrixXd>(nx);
  }

  Index horizon() const { return horizon_; }
  const GpSystem& system() const { return *system_; }

  /// A trajectory sized for this propagator (the only allocation of propagation).
  Trajectory make_trajectory() const {
    const Index nx = system_->state_dim(), nu = system_->input_dim();
    Trajectory t;
    t.state_mean.assign(std::size_t(horizon_ + 1), VectorXd::Zero(nx));
    t.state_cov.assign(std::size_t(horizon_ + 1), MatrixXd::Zero(nx, nx));
    t.input_mean.assign(std::size_t(horizon_), VectorXd::Zero(nu));
    t.gp.assign(std::size_t(horizon_), Moments(system_->gp_input_dim(), system_->gp_output_dim()));
    t.jacobian.assign(std::size_t(horizon_), MatrixXd::Zero(nx, nx + nu));
    t.nominal.assign(std::size_t(horizon_), VectorXd::Zero(nx));
    return t;
  }

  /// Propagates from x(0) ~ N(x0, Σ0) under the mean inputs (column i = μu(i), nu × Np).
  /// Σ0 defaults to 0 (a measured state, eq. (17)). Writes every stage into `out` (from
  /// make_trajectory()); on failure out.status says why and where, and the stages after
  /// the failure are left as they were.
  PropagationStatus propagate(MomentMethod method, const Eigen::Ref<const VectorXd>& x0,
                              const Eigen::Ref<const MatrixXd>& inputs, Trajectory& out) {
    return propagate(method, x0, MatrixXd::Zero(0, 0), inputs, out);
  }

  PropagationStatus propagate(MomentMethod method, const Eigen::Ref<const VectorXd>& x0,
                              const Eigen::Ref<const MatrixXd>& cov0,
                              const Eigen::Ref<const MatrixXd>& inputs, Trajectory& out) {
    const Index nx = system_->state_dim(), nu = system_->input_dim();
    if (x0.size() != nx || inputs.rows() != nu || inputs.cols() != horizon_ ||
        (cov0.size() != 0 && (cov0.rows() != nx || cov0.cols() != nx)) ||
        out.horizon() != horizon_)
      throw std::invalid_argument(
          "Propagator::propagate: x0 must have " + std::to_string(nx) + " entries, inputs be " +
          std::to_string(nu) + " x " + std::to_string(horizon_) +
          ", cov0 empty or nx x nx, and the trajectory come from make_trajectory()");
    out.failed_stage = -1;
    out.moment_status = MomentStatus::success;
    if (!x0.allFinite() || !inputs.allFinite() || !cov0.allFinite())
      return fail(out, PropagationStatus::input_not_finite, 0);
    out.state_mean[0] = x0;
    if (cov0.size() == 0) out.state_cov[0].setZero();
    else {
      out.state_cov[0] = cov0;
      symmetrize(out.state_cov[0]);
    }
    for (Index i = 0; i < horizon_; ++i) {
      out.input_mean[std::size_t(i)] = inputs.col(i);
      const PropagationStatus s = step(method, i, out);
      if (s != PropagationStatus::success) return fail(out, s, i);
    }
    out.status = PropagationStatus::success;
    return out.status;
  }

 private:
  // (M + Mᵀ)/2 in place, without a temporary.
  static void symmetrize(MatrixXd& m) {
    for (Index j = 0; j < m.cols(); ++j)
      for (Index i = j + 1; i < m.rows(); ++i) m(i, j) = m(j, i) = 0.5 * (m(i, j) + m(j, i));
  }

  static PropagationStatus fail(Trajectory& out, PropagationStatus s, Index stage) {
    out.status = s;
    out.failed_stage = stage;
    return s;
  }

  // One stage of (12): from (μx(i), Σx(i), μu(i)) to (μx(i+1), Σx(i+1)).
  PropagationStatus step(MomentMethod method, Index i, Trajectory& out) {
    const auto si = std::size_t(i);
    const MatrixXd& sigma_x = out.state_cov[si];
    x_ = out.state_mean[si];
    u_ = out.input_mean[si];
    w_mean_ << x_, u_;
    MatrixXd& af = out.jacobian[si];
    linearization_.linearize(x_, u_, out.nominal[si], af);

    // Σw = T Σx Tᵀ, T = [I; −K] (18).
    tmp_w_x_.noalias() = transform_ * sigma_x;
    cov_w_.noalias() = tmp_w_x_ * transform_.transpose();

    VectorXd& mean_next = out.state_mean[si + 1];
    MatrixXd& cov_next = out.state_cov[si + 1];
    mean_next = out.nominal[si];
    tmp_x_w_.noalias() = af * cov_w_;
    cov_next.noalias() = tmp_x_w_ * af.transpose();

    if (system_->has_gp()) {
      const MatrixXd& s = system_->gp_input_selection();
      const MatrixXd& bd = system_->gp_output_matrix();
      gp_mean_.noalias() = s * w_mean_;
      cov_ws_t_.noalias() = cov_w_ * s.transpose();  // Σw Sᵀ (nw × D)
      gp_cov_.noalias() = s * cov_ws_t_;
      symmetrize(gp_cov_);
      Moments& m = out.gp[si];
      const MomentStatus ms = evaluator_->evaluate(method, gp_mean_, gp_cov_, m);
      if (ms != MomentStatus::success) {
        out.moment_status = ms;
        return PropagationStatus::moments_failed;
      }
      mean_next.noalias() += bd * m.mean;
      cov_wz_.noalias() = cov_ws_t_ * m.cross_gain;  // Cov(w, z) = Σw Sᵀ G
      af_cov_wz_.noalias() = af * cov_wz_;
      bd_t_.noalias() = m.cov * bd.transpose();
      cov_next.noalias() += af_cov_wz_ * bd.transpose();
      cov_next.noalias() += bd * af_cov_wz_.transpose();
      cov_next.noalias() += bd * bd_t_;
    }
    cov_next += system_->process_noise();
    symmetrize(cov_next);
    if (!mean_next.allFinite() || !cov_next.allFinite()) return PropagationStatus::state_not_finite;
    ldlt_.compute(cov_next);
    const double scale = std::max(1.0, cov_next.cwiseAbs().maxCoeff());
    if (ldlt_.info() != Eigen::Success || ldlt_.vectorD().minCoeff() < -1e-9 * scale)
      return PropagationStatus::covariance_not_psd;
    return PropagationStatus::success;
  }

  const GpSystem* system_;
  Index horizon_;
  NominalLinearization linearization_;
  std::optional<MomentEvaluator> evaluator_;  // empty without a GP
  VectorXd w_mean_, gp_mean_, x_, u_;
  MatrixXd transform_, cov_w_, tmp_w_x_, tmp_x_w_, gp_cov_, cov_ws_t_, cov_wz_, af_cov_wz_,
      bd_t_;
  Eigen::LDLT<MatrixXd> ldlt_;
};

}  // namespace gpmpc
