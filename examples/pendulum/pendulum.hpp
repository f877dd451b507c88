/// \file
/// Your own plant, from a log to a running controller: a pendulum whose joint friction the
/// nominal model does not know (docs/tutorial.md walks through pendulum.cpp).
///
///   plant:       θ̈ = −(g/l) sin θ + u/(m l²) − τf(θ̇)/(m l²),  τf(ω) = Fc tanh(ω/ωc) + b ω
///   nominal f:   one midpoint step of the frictionless pendulum, x = (θ, ω), Ts = 0.05 s
///   learned g:   one GP on w̃ = ω, an acceleration entering through Bd = (Ts²/2, Ts)ᵀ
///   controller:  tracks θ (C = [1 0]), input box |u| ≤ 8 N·m, speed limit |ω| ≤ 2.5 rad/s,
///                both as chance constraints, ancillary feedback K from an LQR.
#pragma once

#include <memory>
#include <string>

#include "common/report.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/model/gp_system.hpp"
#include "gpmpc/mpc/problem.hpp"
#include "gpmpc/sim/plant.hpp"

namespace gpmpc::examples::pendulum {

/// Everything the example fixes.
struct Settings {
  double sampling_period = 0.05;    ///< Ts
  Index horizon = 25;               ///< Np (1.25 s)
  Index steps = 400;                ///< closed-loop steps (20 s, four periods of the reference)
  Index log_steps = 600;            ///< excitation log (30 s)
  double measurement_noise = 1e-3;  ///< std of the logged θ and ω
  Index max_dictionary = 40;        ///< dictionary size of the friction GP
  std::uint64_t seed = 3;
};

/// The true friction torque τf(ω) (unknown to the controller).
double friction_torque(double velocity);

/// The true plant under zero-order hold.
ZohPlant make_plant(const Settings& settings);

/// Runs the plant under a random, piecewise-constant torque and writes the log as CSV with
/// the columns t, theta, omega, u (one row per sample, u(k) applied over [t(k), t(k+1))).
void write_excitation_log(const Settings& settings, const std::string& csv_path);

/// Reads such a log and fits the friction GP on its transitions: the residual targets
/// z(k) = Bd⁺ (x(k+1) − f(x(k), u(k))) at w̃(k) = ω(k), fitted with fit_model()'s defaults
/// (the code path of `gpmpc fit`), at most max_dictionary points kept. Writes the targets to
/// `training_csv` (columns omega, z), so that `gpmpc fit` can be run on them.
GpModel fit_friction_model(const Settings& settings, const std::string& log_csv,
                           const std::string& training_csv);

/// The prediction model x+ = f(x, u) + Bd g(ω) with C = [1 0] and the LQR feedback K.
GpSystem make_system(std::shared_ptr<const GpModel> gp, const Settings& settings);

/// The tracking problem: Q = 100, R = 0.01, |u| ≤ 8 with pu = 0.95, |ω| ≤ 2.5 with px = 0.95.
MpcProblem make_problem(const GpSystem& system, const Settings& settings);

/// The angle reference θr(t) = 0.6 sin(2πt/5) + 0.3 sin(4πt/5).
double reference_at(double t);

/// Runs "LPV-EM" or "NL-EM" in closed loop on the true plant from rest at θ = 0.
/// \throws std::invalid_argument on another name.
ControllerRun run_controller(const std::string& name, const MpcProblem& problem,
                             const Settings& settings, const ProgressCallback& progress = {});

}  // namespace gpmpc::examples::pendulum
