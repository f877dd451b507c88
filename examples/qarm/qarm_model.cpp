// The QArm example's arm: geometry and inertias, rigid-body dynamics through KDL, kinematics,
// the computed-torque plant and the mismatch measures (see qarm_model.hpp).
#include "qarm/qarm_model.hpp"

#include <algorithm>
#include <cmath>
#include <kdl/chain.hpp>
#include <kdl/chaindynparam.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <random>
#include <stdexcept>

namespace gpmpc::examples::qarm {

namespace {

constexpr double kGravity = 9.81;
constexpr double kDeg = kPi / 180;
// Geometry (DH): base height, upper arm (hypotenuse of 0.35 up and 0.05 forward), forearm to
// the end effector, and where the wrist joint sits on the forearm.
constexpr double kBaseHeight = 0.14;
constexpr double kUpperArm = 0.353553;
constexpr double kForearm = 0.40;
constexpr double kWristOnForearm = 0.25;
const double kBeta = std::atan(0.05 / 0.35);

KDL::Chain make_chain(const ArmParameters& p) {
  // θ = φ − (0, π/2 − β, β, 0): KDL's joint angle is φ, the offset sits in the segment frame.
  const double a[4] = {0, kUpperArm, 0, 0};
  const double alpha[4] = {-kPi / 2, 0, -kPi / 2, 0};
  const double d[4] = {kBaseHeight, 0, 0, kForearm};
  const double offset[4] = {0, -(kPi / 2 - kBeta), -kBeta, 0};
  KDL::Chain chain;
  for (int i = 0; i < 4; ++i) {
    const LinkInertia& l = p.links[std::size_t(i)];
    KDL::RigidBodyInertia inertia(
        l.mass, KDL::Vector(l.centre_of_mass.x(), l.centre_of_mass.y(), l.centre_of_mass.z()),
        KDL::RotationalInertia(l.inertia.x(), l.inertia.y(), l.inertia.z(), 0, 0, 0));
    if (i == 3)  // the payload: a point mass at the end effector (the origin of frame 4)
      inertia = inertia + KDL::RigidBodyInertia(p.payload_mass);
    chain.addSegment(KDL::Segment(KDL::Joint(KDL::Joint::RotZ),
                                  KDL::Frame::DH(a[i], alpha[i], d[i], offset[i]), inertia));
  }
  return chain;
}

KDL::JntArray to_kdl(const Vector4d& v) {
  KDL::JntArray j(4);
  j.data = v;
  return j;
}

}  // namespace

JointLimits joint_limits() {
  JointLimits l;
  l.lower << -170 * kDeg, -85 * kDeg, -95 * kDeg, -160 * kDeg;
  l.upper << 170 * kDeg, 85 * kDeg, 75 * kDeg, 160 * kDeg;
  l.speed = kPi / 2;
  l.acceleration = kPi / 3;
  return l;
}

ArmParameters scaled_parameters(const std::array<double, 4>& mass, const std::array<double, 4>& com,
                                const std::array<double, 4>& inertia, double payload) {
  // Published: masses, centre-of-mass distance from the proximal joint along the link's axis,
  // (axial, lateral) inertia about the centre of mass.
  const double m[4] = {0.7906, 0.4591, 0.269, 0.257};
  const double s[4] = {0.0399, 0.1071, 0.1561, 0.0998};
  const double axial[4] = {1.489e-3, 1.922e-4, 2.679e-4, 6.528e-4};
  const double lateral[4] = {0.5 * 1.489e-3, 9.610e-3, 2.069e-3, 1.120e-3};
  ArmParameters p;
  for (std::size_t i = 0; i < 4; ++i) {
    const double dist = s[i] * com[i], ax = axial[i] * inertia[i], lat = lateral[i] * inertia[i];
    LinkInertia& l = p.links[i];
    l.mass = m[i] * mass[i];
    switch (i) {
      case 0:  // base: its axis z0 is −y1; the base joint sits at (0, 0.14, 0) in frame 1
        l.centre_of_mass = Vector3d(0, kBaseHeight - dist, 0);
        l.inertia = Vector3d(lat, ax, lat);
        break;
      case 1:  // upper arm along x2; the shoulder sits at (−0.3536, 0, 0) in frame 2
        l.centre_of_mass = Vector3d(-kUpperArm + dist, 0, 0);
        l.inertia = Vector3d(ax, lat, lat);
        break;
      case 2:  // forearm from the elbow (origin of frame 3) along z3
        l.centre_of_mass = Vector3d(0, 0, dist);
        l.inertia = Vector3d(lat, lat, ax);
        break;
      default:  // gripper from the wrist joint (0.25 m from the elbow) towards frame 4
        l.centre_of_mass = Vector3d(0, 0, kWristOnForearm - kForearm + dist);
        l.inertia = Vector3d(lat, lat, ax);
    }
  }
  p.payload_mass = payload;
  return p;
}

ArmParameters nominal_parameters() {
  return scaled_parameters({1, 1, 1, 1}, {1, 1, 1, 1}, {1, 1, 1, 1}, 0);
}

ArmParameters true_parameters() {
  // Chosen so that (39a) ≈ 0.22 and (39b) ≈ 0.26 as in the paper: inertias perturbed more
  // than masses (they enter H but not gravity, which dominates h), a small payload.
  return scaled_parameters({1.05, 0.97, 1.06, 1.04}, {1, 1.04, 1.05, 1.03},
                           {1.375, 0.75, 1.4375, 1.3125}, 0.045);
}

// ---------------------------------------------------------------------------------------------
// Rigid-body dynamics through KDL (its solvers keep internal state: mutable).

struct ArmDynamics::Impl {
  KDL::Chain chain;
  ArmParameters parameters;
  mutable KDL::ChainDynParam dynamics;
  mutable KDL::ChainFkSolverPos_recursive kinematics;
  mutable KDL::JntSpaceInertiaMatrix mass{4};
  mutable KDL::JntArray torque{4};
  explicit Impl(const ArmParameters& p)
      : chain(make_chain(p)),
        parameters(p),
        dynamics(chain, KDL::Vector(0, 0, -kGravity)),
        kinematics(chain) {}
};

ArmDynamics::ArmDynamics(const ArmParameters& parameters)
    : impl_(std::make_unique<Impl>(parameters)) {}
ArmDynamics::~ArmDynamics() = default;
ArmDynamics::ArmDynamics(ArmDynamics&&) noexcept = default;
ArmDynamics& ArmDynamics::operator=(ArmDynamics&&) noexcept = default;

Matrix4d ArmDynamics::mass_matrix(const Vector4d& q) const {
  impl_->dynamics.JntToMass(to_kdl(q), impl_->mass);
  return impl_->mass.data;
}

Vector4d ArmDynamics::gravity(const Vector4d& q) const {
  impl_->dynamics.JntToGravity(to_kdl(q), impl_->torque);
  return impl_->torque.data;
}

Vector4d ArmDynamics::bias(const Vector4d& q, const Vector4d& qdot) const {
  impl_->dynamics.JntToCoriolis(to_kdl(q), to_kdl(qdot), impl_->torque);
  const Vector4d coriolis = impl_->torque.data;
  return coriolis + gravity(q);
}

Vector4d ArmDynamics::acceleration(const Vector4d& q, const Vector4d& qdot,
                                   const Vector4d& torque) const {
  return mass_matrix(q).llt().solve(torque - bias(q, qdot));
}

double ArmDynamics::kinetic_energy(const Vector4d& q, const Vector4d& qdot) const {
  return 0.5 * qdot.dot(mass_matrix(q) * qdot);
}

double ArmDynamics::potential_energy(const Vector4d& q) const {
  const KDL::JntArray jq = to_kdl(q);
  double v = 0;
  for (int i = 0; i < 4; ++i) {
    KDL::Frame frame;  // DH frame i + 1 in the world
    impl_->kinematics.JntToCart(jq, frame, i + 1);
    const LinkInertia& l = impl_->parameters.links[std::size_t(i)];
    const KDL::Vector com =
        frame * KDL::Vector(l.centre_of_mass.x(), l.centre_of_mass.y(), l.centre_of_mass.z());
    v += l.mass * kGravity * com.z();
    if (i == 3) v += impl_->parameters.payload_mass * kGravity * frame.p.z();
  }
  return v;
}

Vector3d ArmDynamics::end_effector(const Vector4d& q) const {
  KDL::Frame frame;
  impl_->kinematics.JntToCart(to_kdl(q), frame);
  return Vector3d(frame.p.x(), frame.p.y(), frame.p.z());
}

// In the vertical plane of the arm (r horizontal from the base axis, z up), with a = φ2 + β
// and b = φ2 + φ3: shoulder → elbow = L2 (sin a, cos a), elbow → end effector = L3 (cos b, −sin b).
Vector3d forward_kinematics(const Vector4d& q) {
  const double a = q[1] + kBeta, b = q[1] + q[2];
  const double r = kUpperArm * std::sin(a) + kForearm * std::cos(b);
  const double z = kBaseHeight + kUpperArm * std::cos(a) - kForearm * std::sin(b);
  return Vector3d(r * std::cos(q[0]), r * std::sin(q[0]), z);
}

Vector4d inverse_kinematics(const Vector3d& position, double wrist) {
  const double r = std::hypot(position.x(), position.y());
  const double z = position.z() - kBaseHeight;
  // |shoulder → end effector|² = L2² + L3² + 2 L2 L3 sin(a − b), a − b = β − φ3.
  const double c =
      (r * r + z * z - kUpperArm * kUpperArm - kForearm * kForearm) / (2 * kUpperArm * kForearm);
  if (!(std::abs(c) <= 1)) throw std::domain_error("inverse_kinematics: point out of reach");
  const double delta = std::asin(c);  // the elbow-up branch (φ3 near 0 at the home pose)
  // Both links written as L (sin θ, cos θ): the target's angle from the vertical minus the
  // angle of the arm's shape at a = 0.
  const double target = std::atan2(r, z);
  const double shape =
      std::atan2(kForearm * std::cos(delta), kUpperArm + kForearm * std::sin(delta));
  const double a = target - shape;
  return Vector4d(std::atan2(position.y(), position.x()), a - kBeta, kBeta - delta, wrist);
}

// ---------------------------------------------------------------------------------------------
// The plant (36).

ComputedTorqueArm::ComputedTorqueArm(const ArmParameters& assumed, const ArmParameters& actual)
    : assumed_(assumed), actual_(actual) {}

Vector4d ComputedTorqueArm::acceleration(const Vector4d& q, const Vector4d& qdot,
                                         const Vector4d& u) const {
  const Vector4d torque = assumed_.mass_matrix(q) * u + assumed_.bias(q, qdot);  // (35)
  return actual_.acceleration(q, qdot, torque);                                  // (34)
}

ZohPlant make_plant(bool oracle, int substeps) {
  auto arm = std::make_shared<const ComputedTorqueArm>(
      oracle ? true_parameters() : nominal_parameters(), true_parameters());
  return ZohPlant(
      kStates, kJoints,
      [arm](double, const VectorXd& x, const VectorXd& u, VectorXd& xdot) {
        xdot.head<4>() = x.tail<4>();
        xdot.tail<4>() = arm->acceleration(x.head<4>(), x.tail<4>(), u);
      },
      kSamplingPeriod, substeps);
}

Mismatch mismatch_measures(Index grid, Index samples, std::uint64_t seed) {
  return mismatch_measures(true_parameters(), grid, samples, seed);
}

Mismatch mismatch_measures(const ArmParameters& truth, Index grid, Index samples,
                           std::uint64_t seed) {
  const ArmDynamics assumed(nominal_parameters()), actual(truth);
  const JointLimits lim = joint_limits();
  Mismatch m;
  for (Index i = 0; i < grid; ++i)
    for (Index j = 0; j < grid; ++j) {
      Vector4d q = Vector4d::Zero();
      q[1] = lim.lower[1] + (lim.upper[1] - lim.lower[1]) * double(i) / double(grid - 1);
      q[2] = lim.lower[2] + (lim.upper[2] - lim.lower[2]) * double(j) / double(grid - 1);
      const Matrix4d h = assumed.mass_matrix(q);
      m.mass_matrix = std::max(m.mass_matrix, (h - actual.mass_matrix(q)).norm() / h.norm());
    }
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  for (Index s = 0; s < samples; ++s) {
    Vector4d q = Vector4d::Zero(), qdot;
    for (Index k = 1; k < 3; ++k) q[k] = lim.lower[k] + (lim.upper[k] - lim.lower[k]) * unit(rng);
    for (Index k = 0; k < 4; ++k) qdot[k] = lim.speed * (2 * unit(rng) - 1);
    const Vector4d h = assumed.bias(q, qdot);
    m.bias = std::max(m.bias, (h - actual.bias(q, qdot)).norm() / h.norm());
  }
  return m;
}

Eigen::MatrixXd zoh_state_matrix() {
  Eigen::MatrixXd phi = Eigen::MatrixXd::Identity(kStates, kStates);
  phi.topRightCorner(4, 4) = kSamplingPeriod * Eigen::MatrixXd::Identity(4, 4);
  return phi;
}

Eigen::MatrixXd zoh_input_matrix() {
  Eigen::MatrixXd gamma(kStates, kJoints);
  gamma << 0.5 * kSamplingPeriod * kSamplingPeriod * Eigen::MatrixXd::Identity(4, 4),
      kSamplingPeriod * Eigen::MatrixXd::Identity(4, 4);
  return gamma;
}

}  // namespace gpmpc::examples::qarm
