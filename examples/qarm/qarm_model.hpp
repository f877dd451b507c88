/// \file
/// The QArm example's arm (the paper's §5.1): a Quanser QArm (4-DOF robot arm) under
/// computed-torque control whose assumed rigid-body model differs from the real arm.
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
/// The nominal model of the controllers is four double integrators, discretised exactly under
/// ZOH (Φ, Γ); three GPs learn the base, shoulder and elbow accelerations it misses
/// (qarm_data.hpp, qarm_controllers.hpp).
#pragma once

#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <memory>

#include "gpmpc/sim/plant.hpp"

namespace gpmpc::examples::qarm {

using Vector4d = Eigen::Vector4d;
using Matrix4d = Eigen::Matrix4d;
using Vector3d = Eigen::Vector3d;

constexpr double kPi = 3.14159265358979323846;  ///< π
constexpr double kSamplingPeriod = 0.1;         ///< Ts (s)
constexpr Index kJoints = 4;
constexpr Index kStates = 8;     ///< x = (q, q̇)
constexpr Index kGpOutputs = 3;  ///< the GPs: base, shoulder and elbow accelerations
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

}  // namespace gpmpc::examples::qarm
