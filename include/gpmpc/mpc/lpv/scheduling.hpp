/// \file
/// The scheduling of iterated LPV-MPC (Algorithm 1): the Gaussian states and mean inputs
/// along which the QP (27) is frozen, and the model evaluated at them.
#pragma once

#include <vector>

#include "gpmpc/model/propagation.hpp"

namespace gpmpc {

/// The scheduling p(i) = (μx(i), μu(i), Σx(i)), i = 0..Np (μu for i < Np), and the model at
/// it: the GP moments and the linearisation of f at each p(i), i < Np, which (23)–(26) are
/// evaluated at. A value: sized once by Scheduler::make_scheduling(), then assigned in place
/// without allocating.
struct Scheduling {
  std::vector<VectorXd> state_mean;       ///< μx(i), i = 0..Np.
  std::vector<VectorXd> input_mean;       ///< μu(i), i = 0..Np−1.
  std::vector<MatrixXd> state_cov;        ///< Σx(i), i = 0..Np.
  std::vector<StageLinearization> model;  ///< The stage data at p(i), i = 0..Np−1.

  /// Np.
  Index horizon() const { return Index(input_mean.size()); }
  /// Copies p(i) from `other`, not the model at it (e.g. to keep the previous scheduling).
  void assign_point(const Scheduling& other);
};

/// A scheduling sized for the propagator's system and horizon, at zero (allocates).
Scheduling make_scheduling(const Propagator& propagator);

/// max over i < Np of ‖p(i) − q(i)‖∞ over the means, inputs and covariances: the change of
/// the scheduling that (29) stops on.
double scheduling_change(const Scheduling& p, const Scheduling& q);

/// The change (29) from the scheduling p to the simulation (12) of a plan, whose states,
/// inputs and covariances would be the next scheduling.
double scheduling_change(const Scheduling& p, const Trajectory& simulation);

/// Sets the schedulings of Algorithm 1 and evaluates the model at them with one moment
/// method. Does not allocate after construction.
class Scheduler {
 public:
  /// \param propagator sizes the workspace (its system's state dimension).
  /// \param method     the moment method the model is evaluated with at each scheduling.
  Scheduler(const Propagator& propagator, MomentMethod method);

  /// (28): p(i) = (x0, 0, 0) at every stage, the model evaluated there.
  void at_rest(const VectorXd& x0, Propagator& propagator, Scheduling& p);
  /// p = the simulation of a plan: its states, inputs, covariances and stage data.
  void on_simulation(const Trajectory& simulation, Scheduling& p) const;
  /// The acceleration (31): the QP's predicted means μ̂x (nx × (Np + 1)) with the simulation's
  /// inputs and covariances, the model evaluated there.
  void on_prediction(const Eigen::Ref<const MatrixXd>& predicted_states,
                     const Trajectory& simulation, Propagator& propagator, Scheduling& p);

 private:
  // The stage data at p(i) for every i < Np. A stage the model rejects keeps what the
  // evaluation left; the QP built on it is checked for finiteness.
  void evaluate_model(Propagator& propagator, Scheduling& p);

  MomentMethod method_;
  VectorXd next_mean_;  // the propagation's next state, unused here
  MatrixXd next_cov_;
};

}  // namespace gpmpc
