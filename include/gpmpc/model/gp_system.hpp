/// \file
/// The GP-augmented prediction model x+ = f(x, u) + Bd·g(S·w) + v, w = (x, u), y = Cx (1).
#pragma once

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>

#include "gpmpc/fwd.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/model/moment_source.hpp"
#include "gpmpc/model/nominal_dynamics.hpp"
#include "gpmpc/parallel/thread_pool.hpp"

namespace gpmpc {

/// Everything the mean–variance propagation needs to know about the plant (docs/method.md §1, §4):
/// the nominal model f, the learned term g (nz GP outputs on w̃ = S·w ∈ R^D) entering through
/// Bd (nx × nz), the output matrix C (ny × nx), the ancillary feedback u = μu − K(x − μx)
/// (K: nu × nx, eq. (18)), the noise option of the GP moments and an additive process-noise
/// covariance Σv (nx × nx) beyond the GP's own noise.
///
/// Defaults: no GP (nz = 0), C = I, K = 0, Σv = 0, GP noise excluded. Every setter validates
/// the sizes and values at once and throws std::invalid_argument naming the mismatch.
class GpSystem {
 public:
  /// A system with the nominal model only (no learned term).
  explicit GpSystem(NominalDynamics nominal) : nominal_(std::move(nominal)) {
    const Index nx = state_dim();
    output_matrix_ = MatrixXd::Identity(nx, nx);
    feedback_gain_ = MatrixXd::Zero(input_dim(), nx);
    process_noise_ = MatrixXd::Zero(nx, nx);
    gp_output_matrix_.resize(nx, 0);
    gp_input_selection_.resize(0, nx + input_dim());
  }

  /// A system with a learned term: x+ = f(w) + Bd·g(S·w).
  /// \param nominal    f.
  /// \param gp         nz ≥ 1 outputs on a D-dimensional input (shared: propagators keep it).
  /// \param bd         Bd, nx × nz.
  /// \param selection  S, D × (nx + nu), so that the GP input is w̃ = S·w.
  GpSystem(NominalDynamics nominal, std::shared_ptr<const GpModel> gp, MatrixXd bd,
           MatrixXd selection)
      : GpSystem(std::move(nominal)) {
    if (!gp) throw std::invalid_argument("GpSystem: the GP model is null");
    const Index nx = state_dim(), nw = nx + input_dim();
    require_size("Bd", bd, nx, gp->output_dim());
    require_size("S (GP input selection)", selection, gp->input_dim(), nw);
    gp_ = std::move(gp);
    gp_output_matrix_ = std::move(bd);
    gp_input_selection_ = std::move(selection);
  }

  /// C, ny × nx.
  GpSystem& set_output_matrix(MatrixXd c) {
    if (c.cols() != state_dim() || c.rows() < 1)
      throw std::invalid_argument("C must be ny x " + std::to_string(state_dim()) + ", got " +
                                  dims(c));
    require_finite("C", c);
    output_matrix_ = std::move(c);
    return *this;
  }
  /// K, nu × nx: the ancillary feedback u = μu − K(x − μx) of eq. (18).
  GpSystem& set_feedback_gain(MatrixXd k) {
    require_size("K (feedback gain)", k, input_dim(), state_dim());
    feedback_gain_ = std::move(k);
    return *this;
  }
  /// Σv, nx × nx symmetric PSD, added to Σx+ at every step.
  GpSystem& set_process_noise(MatrixXd cov) {
    require_size("process noise covariance", cov, state_dim(), state_dim());
    if ((cov - cov.transpose()).cwiseAbs().maxCoeff() >
        1e-12 * std::max(1.0, cov.cwiseAbs().maxCoeff()))
      throw std::invalid_argument("process noise covariance is not symmetric");
    Eigen::SelfAdjointEigenSolver<MatrixXd> eig(cov, Eigen::EigenvaluesOnly);
    if (eig.eigenvalues().minCoeff() < -1e-12 * std::max(1.0, cov.norm()))
      throw std::invalid_argument("process noise covariance is not positive semi-definite");
    process_noise_ = std::move(cov);
    return *this;
  }
  /// Whether the GP outputs' noise σv,i² enters Σz (and so Σx+): see docs/conventions.md.
  GpSystem& set_gp_noise(Noise noise) {
    gp_noise_ = noise;
    return *this;
  }

  /// The source of the learned term's moments in the double-precision propagations of this
  /// system (every Propagator built on it afterwards: LPV-MPC, the NMPC's values), in place
  /// of a MomentEvaluator of gp(); see MomentSource. An empty factory (the default) restores
  /// the system's own evaluator. The AD propagations (the NMPC's derivatives) always
  /// differentiate the MomentEvaluator of gp(), so a source that changes the moments leaves
  /// those derivatives to the unchanged model.
  /// \throws std::invalid_argument if the system has no GP.
  GpSystem& set_moment_source(MomentSourceFactory factory) {
    if (factory && !has_gp())
      throw std::invalid_argument("GpSystem: a moment source needs a GP (the system has none)");
    moment_source_ = std::move(factory);
    return *this;
  }
  /// The factory of set_moment_source(); empty: the system's own MomentEvaluator.
  const MomentSourceFactory& moment_source() const { return moment_source_; }
  /// Threads that share the exact moments in the system's own MomentEvaluator of every
  /// double-precision propagation built on it afterwards (MomentEvaluator::set_thread_pool:
  /// bitwise the single-threaded moments); nullptr (the default): single-threaded. The
  /// propagators share the pool, one evaluation at a time: one pool per controller thread.
  /// \throws std::invalid_argument if the system has no GP.
  GpSystem& set_moment_thread_pool(std::shared_ptr<ThreadPool> pool) {
    if (pool && !has_gp())
      throw std::invalid_argument(
          "GpSystem: a moment thread pool needs a GP (the system has none)");
    moment_thread_pool_ = std::move(pool);
    return *this;
  }
  /// The pool of set_moment_thread_pool(), or nullptr.
  const std::shared_ptr<ThreadPool>& moment_thread_pool() const { return moment_thread_pool_; }

  /// f
  const NominalDynamics& nominal() const { return nominal_; }
  /// Whether there is a GP term.
  bool has_gp() const { return static_cast<bool>(gp_); }
  const GpModel& gp() const { return *gp_; }  ///< Precondition: has_gp().
  /// The shared GP model (null without one).
  const std::shared_ptr<const GpModel>& gp_pointer() const { return gp_; }
  const MatrixXd& gp_output_matrix() const { return gp_output_matrix_; }      ///< Bd
  const MatrixXd& gp_input_selection() const { return gp_input_selection_; }  ///< S
  const MatrixXd& output_matrix() const { return output_matrix_; }            ///< C
  const MatrixXd& feedback_gain() const { return feedback_gain_; }            ///< K
  const MatrixXd& process_noise() const { return process_noise_; }            ///< Σv
  /// Whether the GP outputs' noise σv,i² enters Σz (set_gp_noise()).
  Noise gp_noise() const { return gp_noise_; }

  Index state_dim() const { return nominal_.state_dim(); }             ///< nx
  Index input_dim() const { return nominal_.input_dim(); }             ///< nu
  Index output_dim() const { return output_matrix_.rows(); }           ///< ny
  Index gp_output_dim() const { return gp_ ? gp_->output_dim() : 0; }  ///< nz
  Index gp_input_dim() const { return gp_ ? gp_->input_dim() : 0; }    ///< D

 private:
  static std::string dims(const MatrixXd& m) {
    return std::to_string(m.rows()) + " x " + std::to_string(m.cols());
  }
  static void require_finite(const std::string& name, const MatrixXd& m) {
    if (!m.allFinite()) throw std::invalid_argument(name + " contains NaN or Inf");
  }
  static void require_size(const std::string& name, const MatrixXd& m, Index rows, Index cols) {
    if (m.rows() != rows || m.cols() != cols)
      throw std::invalid_argument(name + " must be " + std::to_string(rows) + " x " +
                                  std::to_string(cols) + ", got " + dims(m));
    require_finite(name, m);
  }

  NominalDynamics nominal_;
  std::shared_ptr<const GpModel> gp_;
  MatrixXd gp_output_matrix_, gp_input_selection_, output_matrix_, feedback_gain_, process_noise_;
  Noise gp_noise_ = Noise::exclude;
  MomentSourceFactory moment_source_;
  std::shared_ptr<ThreadPool> moment_thread_pool_;
};

}  // namespace gpmpc
