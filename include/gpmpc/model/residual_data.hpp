/// \file
/// Training data of the learned term from measured transitions: what the nominal model misses,
/// seen through Bd, at the GP's inputs S·(x, u) (the plant model (1) solved for g).
#pragma once

#include <Eigen/QR>
#include <stdexcept>
#include <string>
#include <utility>

#include "gpmpc/model/gp_system.hpp"
#include "gpmpc/model/nominal_dynamics.hpp"

namespace gpmpc {

/// The map from one measured transition (x, u, x⁺) to one training sample (w̃, z) of g:
///   w̃ = S·(x, u),   z = Bd⁺ (x⁺ − f(x, u)),
/// with Bd⁺ = (BdᵀBd)⁻¹Bdᵀ the pseudo-inverse of Bd (nx × nz).
///
/// Bd must be injective (rank nz): otherwise two different z give the same x⁺ and a transition
/// cannot tell them apart; the constructor refuses such a Bd. The residual r = x⁺ − f(x, u)
/// may also have a part that no z produces, (I − Bd Bd⁺) r: the nominal model errs in a
/// direction the learned term cannot correct (or the data are noisy there). Bd⁺ drops that
/// part (z is the least-squares fit of Bd z ≈ r); unexplained_fraction() says how large it was.
///
/// One map serves offline fitting (residual_training_data()) and learning in the loop alike,
/// so both see the same targets. sample() does not allocate.
class ResidualMap {
 public:
  /// \param nominal   the nominal model f of the prediction model (1).
  /// \param bd        Bd, nx × nz, of full column rank.
  /// \param selection S, D × (nx + nu).
  /// \throws std::invalid_argument on sizes that disagree, non-finite entries or a Bd that is
  ///         not injective.
  ResidualMap(NominalDynamics nominal, MatrixXd bd, MatrixXd selection)
      : nominal_(std::move(nominal)), bd_(std::move(bd)), selection_(std::move(selection)) {
    const Index nx = nominal_.state_dim(), nu = nominal_.input_dim();
    if (bd_.rows() != nx || bd_.cols() < 1)
      throw std::invalid_argument("ResidualMap: Bd must be " + std::to_string(nx) +
                                  " x nz with nz >= 1, got " + dims(bd_));
    if (selection_.cols() != nx + nu || selection_.rows() < 1)
      throw std::invalid_argument("ResidualMap: S must be D x " + std::to_string(nx + nu) +
                                  " with D >= 1, got " + dims(selection_));
    if (!bd_.allFinite() || !selection_.allFinite())
      throw std::invalid_argument("ResidualMap: Bd and S must be finite");
    const Eigen::ColPivHouseholderQR<MatrixXd> qr(bd_);
    if (qr.rank() < bd_.cols())
      throw std::invalid_argument(
          "ResidualMap: Bd (" + dims(bd_) + ") has rank " + std::to_string(qr.rank()) +
          " < nz = " + std::to_string(bd_.cols()) +
          ": different GP outputs z give the same next state, so a measured transition "
          "cannot determine z; merge the outputs whose columns of Bd are dependent");
    pseudo_inverse_ = qr.solve(MatrixXd::Identity(nx, nx));
    x_.setZero(nx);
    u_.setZero(nu);
    prediction_.setZero(nx);
    residual_.setZero(nx);
    state_input_.setZero(nx + nu);
  }

  /// The map of a GP-augmented system: its f, Bd and S.
  explicit ResidualMap(const GpSystem& system)
      : ResidualMap(system.nominal(), system.gp_output_matrix(), system.gp_input_selection()) {}

  Index state_dim() const { return nominal_.state_dim(); }            ///< nx
  Index input_dim() const { return nominal_.input_dim(); }            ///< nu
  Index gp_input_dim() const { return selection_.rows(); }            ///< D
  Index gp_output_dim() const { return bd_.cols(); }                  ///< nz
  const MatrixXd& pseudo_inverse() const { return pseudo_inverse_; }  ///< Bd⁺, nz × nx

  /// One transition x(k), u(k) → x(k+1) as a sample: gp_input = S·(x, u) (D entries) and
  /// target = Bd⁺ (x⁺ − f(x, u)) (nz entries). Does not allocate.
  /// \return false, leaving the outputs untouched, if an argument has the wrong size or a
  ///         NaN/Inf entry, or if f(x, u) is not finite.
  bool sample(const Eigen::Ref<const VectorXd>& state, const Eigen::Ref<const VectorXd>& input,
              const Eigen::Ref<const VectorXd>& next_state, Eigen::Ref<VectorXd> gp_input,
              Eigen::Ref<VectorXd> target) {
    const Index nx = state_dim(), nu = input_dim();
    if (state.size() != nx || input.size() != nu || next_state.size() != nx ||
        gp_input.size() != gp_input_dim() || target.size() != gp_output_dim())
      return false;
    if (!state.allFinite() || !input.allFinite() || !next_state.allFinite()) return false;
    x_ = state;
    u_ = input;
    nominal_.evaluate(x_, u_, prediction_);
    if (!prediction_.allFinite()) return false;
    residual_.noalias() = next_state - prediction_;
    state_input_ << x_, u_;
    gp_input.noalias() = selection_ * state_input_;
    target.noalias() = pseudo_inverse_ * residual_;
    const double norm = residual_.norm();
    prediction_.noalias() = bd_ * target;  // reuse: the part of r that Bd z reproduces
    unexplained_ = norm > 0 ? (residual_ - prediction_).norm() / norm : 0.0;
    return true;
  }

  /// ‖(I − Bd Bd⁺) r‖ / ‖r‖ of the last successful sample(): 0 when Bd z reproduces the
  /// residual r exactly, 1 when the residual lies entirely outside the range of Bd.
  double unexplained_fraction() const { return unexplained_; }

 private:
  static std::string dims(const MatrixXd& m) {
    return std::to_string(m.rows()) + " x " + std::to_string(m.cols());
  }

  NominalDynamics nominal_;
  MatrixXd bd_, selection_, pseudo_inverse_;
  VectorXd x_, u_, prediction_, residual_, state_input_;
  double unexplained_ = 0;
};

/// Training data of g from a logged trajectory, one sample per transition.
struct ResidualData {
  RowMatrixX<double> inputs;  ///< N × D: w̃(k) = S·(x(k), u(k)), one sample per row.
  MatrixXd targets;           ///< N × nz: z(k) = Bd⁺ (x(k+1) − f(x(k), u(k))).
  /// N: ResidualMap::unexplained_fraction() of each sample. Values near 1 mean the nominal
  /// model errs where Bd cannot correct it: reconsider Bd (or f).
  VectorXd unexplained_fraction;
};

/// The samples (w̃(k), z(k)), k = 0..N−1, of a trajectory x(0..N) (nx × (N+1), column k is
/// x(k)) under the inputs u(0..N−1) (nu × N); ready for fit_model(data.inputs, data.targets).
/// \throws std::invalid_argument on sizes that disagree or a transition that is not finite
///         (naming its index k).
inline ResidualData residual_training_data(ResidualMap& map,
                                           const Eigen::Ref<const MatrixXd>& states,
                                           const Eigen::Ref<const MatrixXd>& inputs) {
  const Index n = inputs.cols();
  if (states.rows() != map.state_dim() || inputs.rows() != map.input_dim() ||
      states.cols() != n + 1)
    throw std::invalid_argument(
        "residual_training_data: states must be " + std::to_string(map.state_dim()) +
        " x (N+1) and inputs " + std::to_string(map.input_dim()) + " x N, got states " +
        std::to_string(states.rows()) + " x " + std::to_string(states.cols()) + " and inputs " +
        std::to_string(inputs.rows()) + " x " + std::to_string(inputs.cols()));
  ResidualData data{RowMatrixX<double>(n, map.gp_input_dim()), MatrixXd(n, map.gp_output_dim()),
                    VectorXd(n)};
  VectorXd w(map.gp_input_dim()), z(map.gp_output_dim());
  for (Index k = 0; k < n; ++k) {
    if (!map.sample(states.col(k), inputs.col(k), states.col(k + 1), w, z))
      throw std::invalid_argument("residual_training_data: transition k = " + std::to_string(k) +
                                  " (x(k), u(k) -> x(k+1)) or f(x(k), u(k)) is not finite");
    data.inputs.row(k) = w.transpose();
    data.targets.row(k) = z.transpose();
    data.unexplained_fraction[k] = map.unexplained_fraction();
  }
  return data;
}

/// residual_training_data() with the map of (f, Bd, S).
inline ResidualData residual_training_data(const NominalDynamics& nominal, const MatrixXd& bd,
                                           const MatrixXd& selection,
                                           const Eigen::Ref<const MatrixXd>& states,
                                           const Eigen::Ref<const MatrixXd>& inputs) {
  ResidualMap map(nominal, bd, selection);
  return residual_training_data(map, states, inputs);
}

}  // namespace gpmpc
