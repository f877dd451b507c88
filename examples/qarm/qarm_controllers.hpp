/// \file
/// The QArm example's closed loop (the paper's §5.1.3–5.1.4): the prediction model, the MPC
/// problem, the reference and the five controllers of Table 1.
///
/// Prediction model (38)/(41): x+ = Φx + Γ(u + vec(g(w̃), 0)), Φ, Γ the exact ZOH
/// discretisation of four double integrators, g three GPs on w̃ = (q2, q3, q̇, u) ∈ R¹⁰ for the
/// base, shoulder and elbow accelerations (the wrist's error is neglected, as in the paper).
///
/// Reference (the closed loop): the end effector runs around an ellipse in front of the arm,
///   p(t) = c + a cos(ωt) e1 + b sin(ωt) e2,  c = (0.40, 0, 0.30) m, a = 0.15 m along
///   e1 = (0, 1, 0) (sideways), b = 0.10 m along e2 = (0.3, 0, 1)/‖·‖ (up, tilted forward),
///   ω = 2π/8.75 s (two laps in the 17.5 s run), the wrist held at φ4 = 0,
/// mapped to joint space by the arm's closed-form inverse kinematics (elbow-up branch). The
/// arm starts at rest at φ = 0, away from the path's start (0.40, 0.15, 0.30).
#pragma once

#include <Eigen/Dense>
#include <memory>
#include <string>
#include <vector>

#include "common/report.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/nmpc.hpp"
#include "qarm/qarm_model.hpp"

namespace gpmpc::examples::qarm {

/// Everything the controllers share (the paper's §5.1.4 defaults).
struct Settings {
  Index horizon = 50;                             ///< Np
  Index steps = 175;                              ///< 17.5 s
  Index k0 = 20;                                  ///< tracking error measured from here
  double state_weight = 10, input_weight = 0.01;  ///< Q = 10 I4, R = 0.01 I4
  double input_bound = 10;                        ///< U = [−10, 10]⁴
  double input_probability = 0.9545;              ///< pu
  double scheduling_tolerance = 1e-3;             ///< εp
  int max_iterations = 20;                        ///< nloop
  int acceleration_iterations = 10;               ///< nacc (the accelerated variant)
  double acceleration_tolerance = 1e-3;           ///< εacc
  /// LPV-EM with ∂μEM/∂μw in A(p) (LpvSettings::em_mean_gradient; Newton-like, so fewer QPs
  /// per cycle, docs/results.md); false: the paper's embedding (14).
  bool em_mean_gradient = true;
  /// Ipopt iterations per step (NL-Taylor): room for the cold first step, which needs several
  /// times the iterations of the warm ones.
  int nmpc_max_iterations = 300;
  /// Ipopt's Hessian (NL-Taylor). Gauss–Newton: the cost is a tracking least-squares problem on
  /// an almost linear model, where it converges from the cold first step and Ipopt's L-BFGS
  /// does not within the iteration limit (the tightened input rows bend with the plan;
  /// docs/mpc.md).
  NmpcHessian nmpc_hessian = NmpcHessian::gauss_newton;
  int nmpc_print_level = 0;  ///< Ipopt's print_level (NL-Taylor)
  /// The manufacturer's position limits (joint_limits()) as soft state chance constraints
  /// (joint_limit_constraints()); false: the paper's setup, without state constraints.
  bool joint_limits = false;
  /// px of the joint limits. The LTI controllers' Σx is 0: for them the limits are
  /// deterministic.
  double state_probability = 0.95;
  /// Threads that share the exact moments of the GP system's propagations (make_system(),
  /// GpSystem::set_moment_thread_pool; bitwise the single-threaded results); 1: none.
  int threads = 2;
};

/// The position rows of the joint limits on x = (q, q̇): q_j ≤ upper_j (row 2j) and
/// −q_j ≤ −lower_j (row 2j + 1). The speed limit |q̇| ≤ π/2 rad/s is left out: the reference's
/// rates stay below half of it and the plans' below it (docs/results.md).
Polytope joint_limit_constraints();
/// The exact penalty of the joint limits' slacks: ρ1 = 10 per rad (Q's weight) and ρ2 = 1 per
/// rad². Larger weights scale the cold first NLP of NL-Taylor so badly that Ipopt stops at its
/// iteration limit (the choice and its evidence are in docs/results.md).
SoftPenalty joint_limit_penalty();

/// How far the measured joint positions of a run left the joint limits.
struct JointLimitViolation {
  Index steps = 0;     ///< logged states with a joint outside its position limits
  double maximum = 0;  ///< the largest excursion beyond a limit, rad (0: none)
};
/// Over every logged state x(k) of the run.
JointLimitViolation joint_limit_violation(const ClosedLoopLog& log);

/// Algorithm 1's settings of the LPV controller `name`: "LPV-EM" (up to nloop QPs),
/// "LPV-EM-acc" (with the acceleration (31)), "LPV-EM-RTI" (the real-time iteration: one QP
/// per step from the shifted plan, the paper's Remark 2), "LTI-Oracle" and "LTI" (one QP
/// with the embedding (14) of the nominal model).
/// \throws std::invalid_argument if `name` is not one of them.
LpvSettings lpv_settings(const Settings& settings, const std::string& name);

/// NL-Taylor's settings: Ipopt on (22) with Taylor moments, the Hessian, iteration limit and
/// print level of `settings`, tolerance 1e-6.
NmpcSettings nmpc_settings(const Settings& settings);

/// The LQR gain of the ideal double integrator, Q_LQR = diag(1, 10, 100, 0.1, 1, 1, 1, 1),
/// R_LQR = I4 (the ancillary feedback K of (18)).
Eigen::MatrixXd ancillary_gain();

/// The prediction model (41): with `gp` the GP-augmented one, without it x+ = Φx + Γu.
/// C = [I4 0], K = ancillary_gain(). With `gp` and threads > 1 its exact moments are shared
/// out on a ThreadPool of that many threads (Settings::threads).
GpSystem make_system(std::shared_ptr<const GpModel> gp, int threads = 1);
/// The problem: Q, R, the input box with pu (tightened only where Σx ≠ 0), Np, and with
/// Settings::joint_limits the soft joint limits with px.
MpcProblem make_problem(const GpSystem& system, const Settings& settings);

/// The reference of the closed loop (see the file comment).
Vector3d reference_end_effector(double t);
Vector4d reference_joints(double t);
/// The fixed rest pose the arm starts from, x(0) = (0, 0).
Eigen::VectorXd initial_state();

/// The controllers, in the order of the paper's Table 1.
const std::vector<std::string>& controller_names();
// LTI-Oracle, LTI, NL-Taylor, LPV-EM, LPV-EM-acc, LPV-EM-RTI

/// What an LPV run recorded beyond the closed-loop log: per step the scheduling difference
/// (29) of each iteration and whether it was accelerated (31) (Fig. 4).
struct SchedulingTrace {
  std::vector<std::vector<double>> difference;
  std::vector<std::vector<bool>> accelerated;
};

/// The mean prediction at k = 0 of a GP controller: μx, Σx and μu over the horizon (Fig. 5).
struct Prediction {
  Eigen::MatrixXd state_mean;  ///< 8 × (Np + 1)
  Eigen::MatrixXd state_std;   ///< 8 × (Np + 1), sqrt of diag Σx
  Eigen::MatrixXd input_mean;  ///< 4 × Np
  Eigen::MatrixXd input_std;   ///< 4 × Np, sqrt of diag KΣxKᵀ
};

/// How far inside the joints' position limits a prediction keeps its ±`sigmas` σ band: the
/// smallest distance, over stages and joints, of μq ± sigmas·σq to the nearer limit, rad
/// (negative: that far outside). +∞ for an empty prediction.
double prediction_limit_margin(const Prediction& p, double sigmas);

/// One controller's closed loop with its extra records.
struct QarmRun {
  ControllerRun run;
  SchedulingTrace scheduling;   ///< LPV controllers only
  Prediction first_prediction;  ///< GP controllers only
};

/// Runs controller `name` on the plant (the oracle plant for LTI-Oracle). `gp_system` is the
/// GP-augmented model, `lti_system` the one without GP.
/// \throws std::invalid_argument on an unknown name.
QarmRun run_controller(const std::string& name, const GpSystem& gp_system,
                       const GpSystem& lti_system, const Settings& settings,
                       const ProgressCallback& progress = {});

}  // namespace gpmpc::examples::qarm
