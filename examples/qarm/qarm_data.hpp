/// \file
/// The QArm example's data and GPs (the paper's §5.1.2): a random joint-space trajectory
/// tracked on the true arm (qarm_model.hpp), the GP inputs w̃ = (q2, q3, q̇, u) and targets
/// z̃ (the acceleration the double integrators miss) of each sample, and the three GPs fitted
/// to them.
#pragma once

#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <optional>

#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/gp/sparse_training.hpp"
#include "qarm/qarm_model.hpp"

namespace gpmpc::examples::qarm {

/// How the training data are generated (the paper's §5.1.2).
struct DataSettings {
  Index waypoints = 121;  ///< random joint-space points of the spline
  Index samples = 5000;   ///< N, recorded at Ts
  std::uint64_t seed = 2023;
  /// Waypoints, speed and acceleration of the spline use this share of the limits; the rest
  /// is room for the tracking error (~0.2 rad) of the PD-corrected computed torque.
  double limit_margin = 0.75;
};

/// The training trajectory and the GP data. Column j of `states`/`inputs` is sample j;
/// `states` has one more column (x after the last input).
struct TrainingData {
  Eigen::MatrixXd states, inputs, reference;  ///< x (8 × N+1), u (4 × N), q_ref (4 × N+1)
  Eigen::MatrixXd reference_acceleration;     ///< q̈_ref at the samples (4 × N)
  RowMatrixX<double> gp_inputs;               ///< w̃ (N × 10)
  Eigen::MatrixXd gp_targets;                 ///< z̃ = Γg†(x+ − Φx − Γu) (N × 3)
  double duration_s = 0;                      ///< of the spline
};
/// A monotone cubic Hermite spline (C¹, no overshoot) through `waypoints` random points inside the
/// position limits (× limit_margin), its knots spaced by the largest joint step and then stretched
/// in time until speed and acceleration are within limit_margin of the limits and the spline fills
/// at least N·Ts (the first N samples are recorded); tracked on the true plant (36) by computed
/// torque at the measured state with the reference's acceleration fed forward and a PD correction,
/// u = q̈r + Kp(qr − q) + Kd(q̇r − q̇). (The paper feeds the torque along the reference forward; on
/// our arm that open loop lets the elbow fall: the gravity stiffness of the forearm exceeds what a
/// PD scaled by H(qr) can hold.)
TrainingData generate_training_data(const DataSettings& options = {});

/// Hyperparameter and dictionary options of the three GPs.
struct GpFitSettings {
  Index training_points = 1000;  ///< subset for the marginal likelihood (seeded)
  /// Dictionary points of the base, shoulder and elbow GPs: the paper's sizes.
  std::array<Index, 3> dictionary_sizes{200, 30, 100};
  /// Stop a dictionary early where the largest posterior variance over the data falls below
  /// this fraction of σg², by this variance rule alone (no accuracy condition; 0: the sizes
  /// above exactly; 1e-2 gives 200, 11, 8 points).
  double variance_threshold = 0;
  /// σv ≥ noise_floor · std(z̃): the targets are noise-free, and without a floor the
  /// likelihood drives σv to zero, leaving Kᵢ so ill-conditioned that βᵢ = Kᵢ⁻¹Zᵢ and the
  /// exact variance (10b) (a difference of large terms) are dominated by rounding.
  double noise_floor = 1e-2;
  /// Set: the three GPs are sparse GPs of this approximation on every sample, with
  /// inducing_sizes inducing inputs, instead of dictionaries (FitSettings::sparse).
  std::optional<SparseApproximation> sparse;
  std::array<Index, 3> inducing_sizes{100, 30, 50};  ///< M of the base, shoulder and elbow GPs.
};
/// Fits the three GPs (hyperparameters by marginal likelihood, dictionaries by max variance).
GpModel fit_gp_model(const TrainingData& data, const GpFitSettings& options = {});

}  // namespace gpmpc::examples::qarm
