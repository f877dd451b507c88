/// \file
/// The paper's academic example (§5.2): a forced Van der Pol oscillator with an unknown
/// velocity friction, learned by a GP from a few noisy samples and compensated by GP-MPC.
///
///   plant (46):       ẋ1 = x2,  ẋ2 = (1 − x1²) x2 − x1 + u + gd(x2)
///   prediction (47):  x+ = f(x, u) + Bd g(x2),  Bd = (0, Ts)ᵀ,  f the explicit Euler step (48)
///
/// The friction is a smooth Stribeck curve (Coulomb + Stribeck bump + viscous),
///   gd(v) = −[Fc + (Fs − Fc) exp(−(v/vs)²)] tanh(v/vε) − b v,
/// with Fc = 1 (Coulomb), Fs = 2.5 (static), vs = 0.4 (Stribeck velocity), vε = 0.1 (the
/// smoothing of the sign) and b = 0.5 (viscous): it opposes the motion, is strongest just
/// after break-away and weakens before the viscous part takes over.
///
/// The reference is periodic with T = 7 s, two periods in the 14 s run:
///   r1(t) = 1.5 sin(ωt) + 0.5 sin(2ωt),  r2(t) = ṙ1(t),  ω = 2π/T,
/// and the oscillator starts on it, x(0) = r(0), so the tracking error measures the control
/// and not an initial offset.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "common/report.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/nmpc.hpp"
#include "gpmpc/mpc/problem.hpp"
#include "gpmpc/sim/plant.hpp"

namespace gpmpc::examples::vanderpol {

/// The true friction gd(v) of the plant (unknown to the controllers).
double friction(double velocity);

/// The continuous-time plant (46) under zero-order hold with sampling period `ts`.
ZohPlant make_plant(double ts);

/// Noisy samples z(j) = gd(v(j)) + e(j), e ~ N(0, noise_variance), at `points` velocities
/// that are not identically distributed (a dense cluster near rest, a sparse spread over
/// |v| ≤ 3), generated from `seed`.
struct TrainingData {
  VectorXd velocity, target;
};
TrainingData make_training_data(Index points, double noise_variance, std::uint64_t seed);

/// One GP on the velocity, hyperparameters by marginal likelihood (4), every point kept.
GpModel fit_friction_model(const TrainingData& data);

/// The reference r(t) = (r1, ṙ1) at t (see the file comment).
Eigen::Vector2d reference_at(double t);

/// Everything the example fixes (the paper's §5.2, defaults as there).
struct Settings {
  double sampling_period = 0.02;  ///< Ts
  Index horizon = 50;             ///< Np
  Index steps = 700;              ///< closed-loop steps (14 s)
  Index training_points = 30;
  double noise_variance = 0.36;  ///< of the friction samples
  std::uint64_t seed = 46;
  double state_weight = 1e4;  ///< Q = q I2
  double input_weight = 0.1;  ///< R
  /// Whether the cost has the trace terms of (20). The LPV QP (25) freezes Σx at the scheduling,
  /// so LPV-EM converges to a stationary point of the cost without them; off (the default),
  /// every controller minimises that same cost and NL-EM vs LPV-EM compares the solvers. On,
  /// the NL controllers also trade tracking for a smaller predicted variance (Σx depends on U
  /// through the GP variance along the path and the Jacobian of f).
  bool variance_cost = false;
  // Algorithm 1 (LPV): εp, nloop, nacc, εacc.
  double scheduling_tolerance = 1e-3;
  int max_iterations = 10;
  int acceleration_iterations = 5;
  double acceleration_tolerance = 1e-3;
};

/// The GP-augmented prediction model (47)–(48) around `gp` (shared with the propagators).
GpSystem make_system(std::shared_ptr<const GpModel> gp, double ts);

/// The GP-MPC problem of §5.2: Q = q I2, R, K = 0, no constraints, trace terms as set.
MpcProblem make_problem(const GpSystem& system, const Settings& settings);

/// Algorithm 1's settings of the LPV controller `name` ("LPV-EM", "LPV-Taylor", "LPV-EM-14",
/// "LPV-EM-RTI").
LpvSettings lpv_settings(const Settings& settings, const std::string& name);

/// Ipopt's settings of the NMPC controller `name` ("NL-EM", "NL-Taylor").
NmpcSettings nmpc_settings(const Settings& settings, const std::string& name);

/// The controllers this example compares, in the order they are run and reported.
/// LPV-EM (Algorithm 1 with the exact mean's gradient in A(p)), NL-EM, NL-Taylor, LPV-Taylor,
/// LPV-EM-14 (Algorithm 1 with the paper's embedding (14)), LPV-EM-RTI (LPV-EM's QP once per
/// step: the real-time iteration of the paper's Remark 2).
const std::vector<std::string>& controller_names();

/// Runs controller `name` (one of controller_names()) in closed loop on the plant.
/// \throws std::invalid_argument on an unknown name.
ControllerRun run_controller(const std::string& name, const MpcProblem& problem,
                             const Settings& settings, const ProgressCallback& progress = {});

}  // namespace gpmpc::examples::vanderpol
