/// \file
/// The paper's headline example (§5.1): a Quanser QArm (4-DOF robot arm) under computed-torque
/// control whose assumed rigid-body model differs from the real arm; three GPs learn the
/// resulting acceleration error and GP-MPC compensates it.
///
/// Rigid-body model (orocos-KDL, `ChainDynParam`): the QArm's standard DH table
///   joint 1 (a, α, d) = (0, −π/2, 0.14), joint 2 (0.353553, 0, 0), joint 3 (0, −π/2, 0),
///   joint 4 (0, 0, 0.40), with θ = φ − (0, π/2 − β, β, 0), β = atan(0.05/0.35);
/// φ are Quanser's joint angles (all zero: upper arm up, forearm horizontal, end effector at
/// (0.45, 0, 0.49) m). The world z axis points up, gravity 9.81 m/s² along −z.
/// Each link's centre of mass lies on the link's axis at the published distance from its
/// proximal joint (link 1: along the base axis z0; link 2: from the shoulder towards the
/// elbow; link 3: the forearm, from the elbow along z3; link 4: the gripper, from the wrist
/// joint, which sits 0.25 m from the elbow on z3, towards the end effector at 0.40 m). The
/// published inertias are (axial, lateral) about the centre of mass, the axial one about the
/// link's axis; link 1's lateral inertia is not published and does not enter the dynamics
/// (the link only turns about its axis), it is set to half the axial one (a disc).
///
/// True arm ("the real QArm", unknown to the controllers), our documented perturbation of the
/// nominal one: masses × (1.05, 0.97, 1.06, 1.04), centre-of-mass distances × (1, 1.04, 1.05,
/// 1.03), inertias × (1.375, 0.75, 1.4375, 1.3125), plus a point payload of 0.045 kg at the end
/// effector (on the wrist axis). Over the joint limits this gives the paper's mismatch measures
/// (39a) max‖H − Ho‖F/‖H‖F and (39b) max‖h − ho‖/‖h‖ close to 0.22 and 0.26
/// (mismatch_measures() computes them).
///
/// Plant (36): τ = H(q)u + h(q, q̇) with the nominal H, h, applied to the true arm
/// Ho q̈ + ho = τ, so q̈ = Ho⁻¹(H u + h − ho); x = (q, q̇) ∈ R⁸, u ∈ R⁴ under ZOH, Ts = 0.1 s.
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
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/report.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/nmpc.hpp"
#include "gpmpc/sim/plant.hpp"

namespace gpmpc::examples::qarm {

using Vector4d = Eigen::Vector4d;
using Matrix4d = Eigen::Matrix4d;
using Vector3d = Eigen::Vector3d;

constexpr double kSamplingPeriod = 0.1;  ///< Ts (s)
constexpr Index kJoints = 4;
constexpr Index kStates = 8;  ///< x = (q, q̇)
constexpr Index kGpOutputs = 3;
constexpr Index kGpInputs = 10;  ///< w̃ = (q2, q3, q̇, u)

/// The manufacturer's limits (Quanser QArm).
struct JointLimits {
  Vector4d lower, upper;  ///< rad: base ±170°, shoulder ±85°, elbow −95°…+75°, wrist ±160°
  double speed;           ///< |q̇| ≤ π/2 rad/s
  double acceleration;  ///< |q̈| ≤ π/3 rad/s²
};
JointLimits joint_limits();

/// One link's inertial data, in the link's DH frame (the KDL segment's tip frame).
struct LinkInertia {
  double mass = 0;          ///< kg
  Vector3d centre_of_mass;  ///< m
  Vector3d inertia;         ///< principal moments about the centre of mass (kg·m²)
};

/// The inertial parameters of the arm (the DH geometry is fixed).
struct ArmParameters {
  std::array<LinkInertia, 4> links;
  double payload_mass = 0;  ///< point mass at the end effector (kg)
};
ArmParameters nominal_parameters();  ///< Quanser's published parameters (the assumed model)
ArmParameters true_parameters();     ///< the perturbed "real" arm (see the file comment)
/// Quanser's parameters with each link's mass, centre-of-mass distance and inertias scaled by
/// the given factors (1: nominal), plus a payload at the end effector.
ArmParameters scaled_parameters(const std::array<double, 4>& mass, const std::array<double, 4>& com,
                                const std::array<double, 4>& inertia, double payload);

/// Rigid-body dynamics H(q) q̈ + h(q, q̇) = τ of an arm, via orocos-KDL.
class ArmDynamics {
 public:
  explicit ArmDynamics(const ArmParameters& parameters);
  ~ArmDynamics();
  ArmDynamics(ArmDynamics&&) noexcept;
  ArmDynamics& operator=(ArmDynamics&&) noexcept;

  Matrix4d mass_matrix(const Vector4d& q) const;                 ///< H(q)
  Vector4d bias(const Vector4d& q, const Vector4d& qdot) const;  ///< h = Coriolis + gravity
  Vector4d gravity(const Vector4d& q) const;                     ///< g(q)
  Vector4d acceleration(const Vector4d& q, const Vector4d& qdot, const Vector4d& torque) const;
  double kinetic_energy(const Vector4d& q, const Vector4d& qdot) const;  ///< ½ q̇ᵀHq̇
  double potential_energy(const Vector4d& q) const;  ///< Σ m g z of links and payload
  Vector3d end_effector(const Vector4d& q) const;    ///< world position of the DH frame 4

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// End-effector position by the closed-form forward kinematics (matches KDL; tested).
Vector3d forward_kinematics(const Vector4d& q);
/// Joint angles reaching `position` with the wrist at `wrist` (elbow-up branch).
/// \throws std::domain_error if the point is out of reach.
Vector4d inverse_kinematics(const Vector3d& position, double wrist = 0);

/// The computed-torque loop of (36): q̈ = Ho⁻¹(H u + h − ho) with H, h of `assumed` and Ho, ho
/// of `actual`. With assumed == actual (the oracle) q̈ = u.
class ComputedTorqueArm {
 public:
  ComputedTorqueArm(const ArmParameters& assumed, const ArmParameters& actual);
  Vector4d acceleration(const Vector4d& q, const Vector4d& qdot, const Vector4d& u) const;
  const ArmDynamics& assumed() const { return assumed_; }
  const ArmDynamics& actual() const { return actual_; }

 private:
  ArmDynamics assumed_, actual_;
};

/// The plant (36) under ZOH with Ts; `oracle` applies perfect computed torque (gd = 0).
ZohPlant make_plant(bool oracle = false, int substeps = 10);

/// The mismatch measures (39): max over the joint limits of ‖H − Ho‖F/‖H‖F (on a grid of
/// (q2, q3), on which H alone depends) and of ‖h − ho‖/‖h‖ (over `samples` random (q2, q3, q̇)
/// within the position and speed limits, seeded).
struct Mismatch {
  double mass_matrix = 0, bias = 0;
};
Mismatch mismatch_measures(Index grid = 61, Index samples = 20000, std::uint64_t seed = 39);
/// The same for any actual arm against the nominal one.
Mismatch mismatch_measures(const ArmParameters& actual, Index grid = 61, Index samples = 20000,
                           std::uint64_t seed = 39);

/// Φ, Γ: the exact ZOH discretisation of four double integrators with Ts.
Eigen::MatrixXd zoh_state_matrix();  ///< Φ (8 × 8)
Eigen::MatrixXd zoh_input_matrix();  ///< Γ (8 × 4)

/// How the training data are generated (the paper's §5.1.2).
struct DataOptions {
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
TrainingData generate_training_data(const DataOptions& options = {});

/// Hyperparameter and dictionary options of the three GPs.
struct GpFitOptions {
  Index training_points = 1000;      ///< subset for the marginal likelihood (seeded)
  double variance_threshold = 1e-2;  ///< dictionary: stop below this fraction of σg²
  Index max_dictionary = 200;
  /// σv ≥ noise_floor · std(z̃): the targets are noise-free, and without a floor the
  /// likelihood drives σv to zero, leaving Kᵢ so ill-conditioned that βᵢ = Kᵢ⁻¹Zᵢ and the
  /// exact variance (10b) (a difference of large terms) are dominated by rounding.
  double noise_floor = 1e-2;
};
/// Fits the three GPs (hyperparameters by marginal likelihood, dictionaries by max variance).
GpModel fit_gp_model(const TrainingData& data, const GpFitOptions& options = {});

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
  /// LPV-EM with ∂μEM/∂μw in A(p) (LpvSettings::em_mean_gradient; Newton-like, ≈ 5 QPs per
  /// cycle instead of 13–18); false: the paper's embedding (14).
  bool em_mean_gradient = true;
  /// Ipopt iterations per step (NL-Taylor): the cold first step takes ≈ 140, the warm ones ≈ 20.
  int nmpc_max_iterations = 300;
  /// Ipopt's Hessian (NL-Taylor). Gauss–Newton: the cost is a tracking least-squares problem on
  /// an almost linear model; Ipopt's L-BFGS did not converge in 200 iterations at the first step
  /// (the tightened input rows bend with the plan), Gauss–Newton does in ≈ 140 and then ≈ 20.
  NmpcHessian nmpc_hessian = NmpcHessian::gauss_newton;
  int nmpc_print_level = 0;  ///< Ipopt's print_level (NL-Taylor)
};

/// Algorithm 1's settings: LPV-EM (accelerated: LPV-EM-acc); single_qp: one QP per step with
/// the embedding (14) (the LTI controllers).
LpvSettings lpv_settings(const Settings& settings, bool accelerated, bool single_qp);

/// NL-Taylor's settings: Ipopt on (22) with Taylor moments, the Hessian, iteration limit and
/// print level of `settings`, tolerance 1e-6.
NmpcSettings nmpc_settings(const Settings& settings);

/// The LQR gain of the ideal double integrator, Q_LQR = diag(1, 10, 100, 0.1, 1, 1, 1, 1),
/// R_LQR = I4 (the ancillary feedback K of (18)).
Eigen::MatrixXd ancillary_gain();

/// The prediction model (41): with `gp` the GP-augmented one, without it x+ = Φx + Γu.
/// C = [I4 0], K = ancillary_gain().
GpSystem make_system(std::shared_ptr<const GpModel> gp);
/// The problem: Q, R, the input box with pu (tightened only where Σx ≠ 0), Np.
MpcProblem make_problem(const GpSystem& system, const Settings& settings);

/// The reference of the closed loop (see the file comment).
Vector3d reference_end_effector(double t);
Vector4d reference_joints(double t);
/// The fixed rest pose the arm starts from, x(0) = (0, 0).
Eigen::VectorXd initial_state();

/// The controllers, in the order of the paper's Table 1.
const std::vector<std::string>& controller_names();
// LTI-Oracle, LTI, NL-Taylor, LPV-EM, LPV-EM-acc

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
