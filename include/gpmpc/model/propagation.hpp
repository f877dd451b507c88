/// \file
/// Mean–variance propagation of the GP-augmented model along a horizon, eq. (11)–(14).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <type_traits>
#include <vector>

#include "gpmpc/model/gp_system.hpp"
#include "gpmpc/moments/evaluator.hpp"
#include "gpmpc/moments/psd_check.hpp"

namespace gpmpc {

/// Outcome of a propagation.
enum class PropagationStatus {
  success,
  input_not_finite,    ///< x(0), Σ0 or an input holds NaN or Inf.
  moments_failed,      ///< The GP moments were rejected at `failed_stage` (see moment_status).
  state_not_finite,    ///< A propagated mean or covariance overflowed.
  covariance_not_psd,  ///< Σx(i+1) came out indefinite beyond rounding at `failed_stage`
                       ///< (PsdCheck: an eigenvalue below about −1e-9·max(1, ‖Σx‖∞)).
};

/// The enumerator's name, e.g. "moments_failed" (as every status's to_string()).
inline const char* to_string(PropagationStatus s) {
  switch (s) {
    case PropagationStatus::success:
      return "success";
    case PropagationStatus::input_not_finite:
      return "input_not_finite";
    case PropagationStatus::moments_failed:
      return "moments_failed";
    case PropagationStatus::state_not_finite:
      return "state_not_finite";
    case PropagationStatus::covariance_not_psd:
      return "covariance_not_psd";
  }
  return "unknown";
}

/// What one stage of (12) used besides its input: the GP moments at w̃(i) and the
/// linearisation of f at (μx(i), μu(i)).
template <typename Scalar>
struct StageLinearizationTpl {
  MomentsTpl<Scalar> gp;     ///< μz, Σz, Cov(w̃, z) and the cross gain at w̃(i).
  MatrixX<Scalar> jacobian;  ///< Af = [∂f/∂x ∂f/∂u] at (μx(i), μu(i)), nx × (nx + nu).
  VectorX<Scalar> nominal;   ///< f(μx(i), μu(i)).
};

/// The propagated Gaussian states x(i) ~ N(μx(i), Σx(i)), i = 0..Np, under the inputs
/// u(i) = μu(i) − K(x(i) − μx(i)). Sized once by PropagatorTpl::make_trajectory().
template <typename Scalar>
struct TrajectoryTpl {
  std::vector<VectorX<Scalar>> state_mean;           ///< μx(i), i = 0..Np (nx each).
  std::vector<MatrixX<Scalar>> state_cov;            ///< Σx(i), i = 0..Np (nx × nx each).
  std::vector<VectorX<Scalar>> input_mean;           ///< μu(i), i = 0..Np−1 (nu each).
  std::vector<StageLinearizationTpl<Scalar>> stage;  ///< i = 0..Np−1.
  Index horizon() const { return static_cast<Index>(input_mean.size()); }  ///< Np
  /// Whether every stage succeeded.
  PropagationStatus status = PropagationStatus::success;
  Index failed_stage = -1;                             ///< Stage of a failure, else −1.
  MomentStatus moment_status = MomentStatus::success;  ///< Set with moments_failed.
  /// Stages whose GP moments came back MomentStatus::inaccurate: propagated with them, but
  /// their variances are not resolved in double precision (docs/method.md §3).
  Index inaccurate_stages = 0;
};

using StageLinearization = StageLinearizationTpl<double>;  ///< A stage in doubles.
using Trajectory = TrajectoryTpl<double>;                  ///< A trajectory in doubles.

/// T = [I; −K], (nx + nu) × nx: the deviation of w = (x, u) from (μx, μu) per deviation of x
/// under the ancillary feedback u = μu − K(x − μx), so that Σw = T Σx Tᵀ (18).
inline MatrixXd feedback_transform(const GpSystem& system) {
  const Index nx = system.state_dim(), nu = system.input_dim();
  MatrixXd t = MatrixXd::Zero(nx + nu, nx);
  t.topRows(nx).setIdentity();
  t.bottomRows(nu) = -system.feedback_gain();
  return t;
}

/// `jacobian` = Af + Bd Gᵀ S, nx × (nx + nu): the Jacobian in w of the mean step (12),
/// μx+ = f(w) + Bd μz(S·w), at `stage`, with Gᵀ S (G = stage.gp.cross_gain) for ∂μz/∂w — the
/// Taylor Jacobian J (13), or the mean gradient of the exact moments. `gp_jacobian` receives
/// Gᵀ S (nz × (nx + nu)). Neither allocates when it comes in with its size.
/// Precondition: system.has_gp().
inline void mean_dynamics_jacobian(const GpSystem& system, const StageLinearization& stage,
                                   MatrixXd& gp_jacobian, MatrixXd& jacobian) {
  jacobian = stage.jacobian;
  gp_jacobian.noalias() = stage.gp.cross_gain.transpose() * system.gp_input_selection();
  jacobian.noalias() += system.gp_output_matrix() * gp_jacobian;
}

/// Propagates (12): μx+ = f(μx, μu) + Bd μz,
/// Σx+ = [Af Bd] [Σw Σwz; Σwzᵀ Σz] [Af Bd]ᵀ + Σv, with Af = [∂f/∂x ∂f/∂u](μx, μu),
/// Σw = [I; −K] Σx [I; −K]ᵀ (18), and (μz, Σz, Σwz = Cov(w, z)) the GP moments at
/// w̃ = S·w by the chosen method: mean-equivalent, Taylor (13) or exact (14).
/// Cov(w, z) = Σw Sᵀ G with G the moments' cross gain, so no singular Σw̃ is ever inverted.
///
/// The moments come from a MomentEvaluator of the system's GP, or, for Scalar = double, from
/// the MomentSource the system's factory makes at construction (GpSystem::set_moment_source).
/// For Scalar = double, setup sizes everything and propagate()/step() do not allocate.
/// Scalar = AutoDiff differentiates a stage (the NMPC reference); it casts the GP once, and
/// again in place (GpModelTpl::assign) at the first step() after the system's GP was
/// rewritten (its revision() changed: online learning, docs/online.md).
template <typename Scalar>
class PropagatorTpl {
 public:
  using Vector = VectorX<Scalar>;               ///< Vector of the scalar type.
  using Matrix = MatrixX<Scalar>;               ///< Matrix of the scalar type.
  using Trajectory = TrajectoryTpl<Scalar>;     ///< What propagate() writes.
  using Stage = StageLinearizationTpl<Scalar>;  ///< One stage of a Trajectory.

  /// \param system  kept by reference (must outlive the propagator).
  /// \param horizon Np ≥ 1.
  PropagatorTpl(const GpSystem& system, Index horizon)
      : system_(&system),
        horizon_(horizon),
        linearization_(system.nominal()),
        psd_(system.state_dim()) {
    if (horizon < 1) throw std::invalid_argument("Propagator: horizon must be >= 1");
    const Index nx = system.state_dim(), nu = system.input_dim(), nw = nx + nu;
    if (system.has_gp()) {
      if constexpr (std::is_same_v<Scalar, double>) {
        if (system.moment_source()) {
          source_ = system.moment_source()(system.gp(), system.gp_noise());
          if (!source_)
            throw std::invalid_argument("Propagator: the system's moment source factory gave null");
        } else {
          evaluator_.emplace(system.gp(), system.gp_noise());
          evaluator_->set_thread_pool(system.moment_thread_pool());
        }
      } else {
        gp_cast_.emplace(system.gp().template cast<Scalar>());
        cast_revision_ = system.gp().revision();
        evaluator_.emplace(*gp_cast_, system.gp_noise());
      }
      const Index d = system.gp_input_dim(), nz = system.gp_output_dim();
      selection_ = system.gp_input_selection().template cast<Scalar>();
      bd_ = system.gp_output_matrix().template cast<Scalar>();
      gp_mean_.setZero(d);
      gp_cov_.setZero(d, d);
      cov_wz_.setZero(nw, nz);
      cov_ws_t_.setZero(nw, d);
      bd_t_.setZero(nz, nx);
      af_cov_wz_.setZero(nx, nz);
    }
    transform_ = feedback_transform(system).template cast<Scalar>();
    process_noise_ = system.process_noise().template cast<Scalar>();
    w_mean_.setZero(nw);
    cov_w_.setZero(nw, nw);
    tmp_w_x_.setZero(nw, nx);
    tmp_x_w_.setZero(nx, nw);
    x_.setZero(nx);
    u_.setZero(nu);
  }

  Index horizon() const { return horizon_; }           ///< Np
  const GpSystem& system() const { return *system_; }  ///< The system propagated.

  /// A stage workspace sized for this system.
  Stage make_stage() const {
    const Index nx = system_->state_dim(), nu = system_->input_dim();
    return Stage{MomentsTpl<Scalar>(system_->gp_input_dim(), system_->gp_output_dim()),
                 Matrix::Zero(nx, nx + nu), Vector::Zero(nx)};
  }

  /// A trajectory sized for this propagator (the only allocation of propagation).
  Trajectory make_trajectory() const {
    const Index nx = system_->state_dim(), nu = system_->input_dim();
    Trajectory t;
    t.state_mean.assign(std::size_t(horizon_ + 1), Vector::Zero(nx));
    t.state_cov.assign(std::size_t(horizon_ + 1), Matrix::Zero(nx, nx));
    t.input_mean.assign(std::size_t(horizon_), Vector::Zero(nu));
    t.stage.assign(std::size_t(horizon_), make_stage());
    return t;
  }

  /// Propagates from x(0) ~ N(x0, 0) (a measured state, eq. (17)) under the mean inputs
  /// (column i = μu(i), nu × Np), into `out` (from make_trajectory()). On failure out.status
  /// says why and where; the stages after it are left as they were.
  /// \throws std::invalid_argument on wrong sizes (a programming error).
  PropagationStatus propagate(MomentMethod method, const Eigen::Ref<const Vector>& x0,
                              const Eigen::Ref<const Matrix>& inputs, Trajectory& out) {
    return propagate(method, x0, Matrix::Zero(0, 0), inputs, out);
  }

  /// As above from x(0) ~ N(x0, cov0); an empty cov0 means 0.
  PropagationStatus propagate(MomentMethod method, const Eigen::Ref<const Vector>& x0,
                              const Eigen::Ref<const Matrix>& cov0,
                              const Eigen::Ref<const Matrix>& inputs, Trajectory& out) {
    const Index nx = system_->state_dim(), nu = system_->input_dim();
    if (x0.size() != nx || inputs.rows() != nu || inputs.cols() != horizon_ ||
        (cov0.size() != 0 && (cov0.rows() != nx || cov0.cols() != nx)) || out.horizon() != horizon_)
      throw std::invalid_argument(
          "Propagator::propagate: x0 must have " + std::to_string(nx) + " entries, inputs be " +
          std::to_string(nu) + " x " + std::to_string(horizon_) +
          ", cov0 empty or nx x nx, and the trajectory come from make_trajectory()");
    out.failed_stage = -1;
    out.moment_status = MomentStatus::success;
    out.inaccurate_stages = 0;
    if (!all_finite(x0) || !all_finite(inputs) || !all_finite(cov0))
      return fail(out, PropagationStatus::input_not_finite, 0, MomentStatus::success);
    out.state_mean[0] = x0;
    if (cov0.size() == 0) {
      out.state_cov[0].setZero();
    } else {
      out.state_cov[0] = cov0;
      symmetrize(out.state_cov[0]);
      if (!positive_semidefinite(out.state_cov[0]))
        return fail(out, PropagationStatus::covariance_not_psd, 0, MomentStatus::success);
    }
    for (Index i = 0; i < horizon_; ++i) {
      const auto si = std::size_t(i);
      out.input_mean[si] = inputs.col(i);
      MomentStatus moment_status = MomentStatus::success;
      const PropagationStatus s =
          step(method, out.state_mean[si], out.state_cov[si], out.input_mean[si], out.stage[si],
               out.state_mean[si + 1], out.state_cov[si + 1], &moment_status);
      if (s != PropagationStatus::success) return fail(out, s, i, moment_status);
      if (moment_status == MomentStatus::inaccurate) ++out.inaccurate_stages;
    }
    out.status = PropagationStatus::success;
    return out.status;
  }

  /// One stage of (12): from (μx, Σx, μu) to (μx+, Σx+), recording the stage's moments and
  /// linearisation in `stage` (from make_stage()). Arguments must not alias each other.
  PropagationStatus step(MomentMethod method, const Vector& mean, const Matrix& cov,
                         const Vector& input, Stage& stage, Vector& mean_next, Matrix& cov_next,
                         MomentStatus* moment_status = nullptr) {
    if constexpr (!std::is_same_v<Scalar, double>) {
      if (gp_cast_ && system_->gp().revision() != cast_revision_) {
        gp_cast_->assign(system_->gp());
        cast_revision_ = system_->gp().revision();
      }
    }
    x_ = mean;
    u_ = input;
    w_mean_ << x_, u_;
    Matrix& af = stage.jacobian;
    linearization_.linearize(x_, u_, stage.nominal, af);

    // Σw = T Σx Tᵀ, T = [I; −K] (18).
    multiply(tmp_w_x_, transform_, cov);
    multiply(cov_w_, tmp_w_x_, transform_.transpose());

    mean_next = stage.nominal;
    multiply(tmp_x_w_, af, cov_w_);
    multiply(cov_next, tmp_x_w_, af.transpose());

    // The system's own evaluator (the default) is tested first: its path has the one test it
    // would have without moment sources; a source's path (double only) one more.
    if (evaluator_) {
      if (!add_gp_term(*evaluator_, method, af, stage.gp, mean_next, cov_next, moment_status))
        return PropagationStatus::moments_failed;
    } else if constexpr (std::is_same_v<Scalar, double>) {
      if (source_ &&
          !add_gp_term(*source_, method, af, stage.gp, mean_next, cov_next, moment_status))
        return PropagationStatus::moments_failed;
    }
    cov_next += process_noise_;
    symmetrize(cov_next);
    if (!all_finite(mean_next) || !all_finite(cov_next)) return PropagationStatus::state_not_finite;
    if (!positive_semidefinite(cov_next)) return PropagationStatus::covariance_not_psd;
    return PropagationStatus::success;
  }

 private:
  // The GP's part of (12) at w̃ = S·w, Σw̃ = S Σw Sᵀ: the moments from `source` into `m`, then
  // μx+ += Bd μz and Σx+ += Af Σwz Bdᵀ + Bd Σwzᵀ Afᵀ + Bd Σz Bdᵀ. False if the moments failed.
  template <typename Source>
  bool add_gp_term(Source& source, MomentMethod method, const Matrix& af, MomentsTpl<Scalar>& m,
                   Vector& mean_next, Matrix& cov_next, MomentStatus* moment_status) {
    multiply(gp_mean_, selection_, w_mean_);
    multiply(cov_ws_t_, cov_w_, selection_.transpose());  // Σw Sᵀ (nw × D)
    multiply(gp_cov_, selection_, cov_ws_t_);
    symmetrize(gp_cov_);
    const MomentStatus ms = source.evaluate(method, gp_mean_, gp_cov_, m);
    if (moment_status) *moment_status = ms;
    if (!holds_moments(ms)) return false;
    multiply_add(mean_next, bd_, m.mean);
    multiply(cov_wz_, cov_ws_t_, m.cross_gain);  // Cov(w, z) = Σw Sᵀ G
    multiply(af_cov_wz_, af, cov_wz_);
    multiply(bd_t_, m.cov, bd_.transpose());
    multiply_add(cov_next, af_cov_wz_, bd_.transpose());
    multiply_add(cov_next, bd_, af_cov_wz_.transpose());
    multiply_add(cov_next, bd_, bd_t_);
    return true;
  }

  template <typename Derived>
  static bool all_finite(const Eigen::MatrixBase<Derived>& m) {
    for (Index j = 0; j < m.cols(); ++j)
      for (Index i = 0; i < m.rows(); ++i)
        if (!std::isfinite(value_of(m(i, j)))) return false;
    return true;
  }

  // dst = lhs · rhs and dst += lhs · rhs. For double, Eigen's products (no allocation at these
  // sizes once the destinations are sized). For AD scalars, coefficient-based products: the
  // GEMM kernel would pack both operands into heap blocks of AD scalars (each as large as
  // its inline derivative storage) at every call, which costs more than the arithmetic.
  template <typename Dst, typename Lhs, typename Rhs>
  static void multiply(Dst& dst, const Lhs& lhs, const Rhs& rhs) {
    if constexpr (std::is_same_v<Scalar, double>)
      dst.noalias() = lhs * rhs;
    else
      dst.noalias() = lhs.lazyProduct(rhs);
  }
  template <typename Dst, typename Lhs, typename Rhs>
  static void multiply_add(Dst& dst, const Lhs& lhs, const Rhs& rhs) {
    if constexpr (std::is_same_v<Scalar, double>)
      dst.noalias() += lhs * rhs;
    else
      dst.noalias() += lhs.lazyProduct(rhs);
  }

  // PsdCheck of the values: a semidefinite Σx (the common case: the GP enters only some
  // states) has rounding-level eigenvalues of either sign; only a clearly negative one is an
  // error.
  bool positive_semidefinite(const Matrix& cov) { return psd_.accepts(cov); }

  // (M + Mᵀ)/2 in place, without a temporary.
  static void symmetrize(Matrix& m) {
    for (Index j = 0; j < m.cols(); ++j)
      for (Index i = j + 1; i < m.rows(); ++i) {
        const Scalar avg = Scalar(0.5) * (m(i, j) + m(j, i));
        m(i, j) = avg;
        m(j, i) = avg;
      }
  }

  static PropagationStatus fail(Trajectory& out, PropagationStatus s, Index stage,
                                MomentStatus moment_status) {
    out.status = s;
    out.failed_stage = stage;
    out.moment_status = moment_status;
    return s;
  }

  const GpSystem* system_;
  Index horizon_;
  NominalLinearizationTpl<Scalar> linearization_;
  std::optional<GpModelTpl<Scalar>> gp_cast_;            // the GP in Scalar (AD only)
  std::uint64_t cast_revision_ = 0;                      // the system GP's, when cast
  std::optional<MomentEvaluatorTpl<Scalar>> evaluator_;  // empty without a GP or with a source
  std::unique_ptr<MomentSource> source_;  // the system's moment source (double only), if any
  Matrix selection_, bd_, transform_, process_noise_;
  Vector w_mean_, gp_mean_, x_, u_;
  Matrix cov_w_, tmp_w_x_, tmp_x_w_, gp_cov_, cov_ws_t_, cov_wz_, af_cov_wz_, bd_t_;
  PsdCheck psd_;
};

/// The propagator in doubles.
using Propagator = PropagatorTpl<double>;

}  // namespace gpmpc
