// The QArm example's model, data, GPs, problem and controllers (see qarm.hpp).
#include "qarm/qarm.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <kdl/chain.hpp>
#include <kdl/chaindynparam.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <random>
#include <stdexcept>

#include "gpmpc/gp/fit.hpp"
#include "gpmpc/mpc/lqr.hpp"
#include "gpmpc/sim/closed_loop.hpp"
#include "gpmpc/sim/lpv_mpc_adapter.hpp"
#include "gpmpc/sim/nmpc_controller_adapter.hpp"

namespace gpmpc::examples::qarm {

namespace {

constexpr double kPi = 3.14159265358979323846;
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

// ---------------------------------------------------------------------------------------------
// Training data.

namespace {

// A monotone piecewise-cubic Hermite spline per joint (Fritsch–Carlson slopes) through the
// waypoints: it never overshoots its waypoints (so it stays inside the position limits) and
// its knot velocities differ from joint to joint, so that the data cover the velocity space
// (a rest-to-rest profile would keep q̇ parallel to each segment's step).
struct JointSpline {
  std::vector<Vector4d> points, slope;  // knot positions and velocities
  std::vector<double> knot;             // knot times
  void evaluate(double t, Vector4d& q, Vector4d& qd, Vector4d& qdd) const {
    const std::size_t n = points.size() - 1;
    t = std::clamp(t, knot.front(), knot.back());
    std::size_t i = std::size_t(std::upper_bound(knot.begin(), knot.end(), t) - knot.begin());
    i = std::clamp<std::size_t>(i, 1, n);
    const double h = knot[i] - knot[i - 1], s = (t - knot[i - 1]) / h;
    const Vector4d &p0 = points[i - 1], &p1 = points[i], m0 = h * slope[i - 1], m1 = h * slope[i];
    const double s2 = s * s, s3 = s2 * s;
    q = (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * p1 +
        (s3 - s2) * m1;
    qd = ((6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * m0 + (-6 * s2 + 6 * s) * p1 +
          (3 * s2 - 2 * s) * m1) /
         h;
    qdd = ((12 * s - 6) * p0 + (6 * s - 4) * m0 + (-12 * s + 6) * p1 + (6 * s - 2) * m1) / (h * h);
  }
  // Knot slopes: zero at the ends and where the neighbouring secants differ in sign, else
  // their weighted harmonic mean (Fritsch–Butland), which keeps each segment monotone.
  void solve() {
    const std::size_t n = points.size() - 1;
    slope.assign(n + 1, Vector4d::Zero());
    for (std::size_t i = 1; i < n; ++i) {
      const double h0 = knot[i] - knot[i - 1], h1 = knot[i + 1] - knot[i];
      const double w0 = 2 * h1 + h0, w1 = h1 + 2 * h0;
      for (Index j = 0; j < 4; ++j) {
        const double d0 = (points[i][j] - points[i - 1][j]) / h0;
        const double d1 = (points[i + 1][j] - points[i][j]) / h1;
        slope[i][j] = d0 * d1 <= 0 ? 0.0 : (w0 + w1) / (w0 / d0 + w1 / d1);
      }
    }
  }
  // Largest |q̇| and |q̈| over all joints on a fine grid.
  void peaks(double& speed, double& acceleration) const {
    speed = acceleration = 0;
    Vector4d q, qd, qdd;
    const double dt = 0.01;
    for (double t = knot.front(); t <= knot.back(); t += dt) {
      evaluate(t, q, qd, qdd);
      speed = std::max(speed, qd.cwiseAbs().maxCoeff());
      acceleration = std::max(acceleration, qdd.cwiseAbs().maxCoeff());
    }
  }
};

JointSpline random_spline(const DataOptions& o, double duration) {
  const JointLimits lim = joint_limits();
  const Vector4d mid = 0.5 * (lim.lower + lim.upper), half = 0.5 * (lim.upper - lim.lower);
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> unit(-1, 1);
  JointSpline spline;
  for (Index p = 0; p < o.waypoints; ++p) {
    Vector4d q;
    for (Index k = 0; k < 4; ++k) q[k] = mid[k] + o.limit_margin * half[k] * unit(rng);
    spline.points.push_back(q);
  }
  // Knot spacing ∝ the largest joint step (1 s per rad to start with), then the whole spline
  // is stretched in time until speed and acceleration are within margin · limits, and further
  // until it fills the requested duration: stretching by c divides q̇ by c and q̈ by c².
  spline.knot.push_back(0);
  for (std::size_t i = 1; i < spline.points.size(); ++i)
    spline.knot.push_back(
        spline.knot.back() +
        std::max(0.2, (spline.points[i] - spline.points[i - 1]).cwiseAbs().maxCoeff()));
  spline.solve();
  double speed, acceleration;
  spline.peaks(speed, acceleration);
  const double stretch = std::max({speed / (o.limit_margin * lim.speed),
                                   std::sqrt(acceleration / (o.limit_margin * lim.acceleration)),
                                   duration / spline.knot.back()});
  for (double& t : spline.knot) t *= stretch;
  spline.solve();
  return spline;
}

// Γg† = (ΓgᵀΓg)⁻¹Γgᵀ, Γg = Γ [I3; 0].
Eigen::MatrixXd gp_output_pseudoinverse() {
  const Eigen::MatrixXd gamma_g = zoh_input_matrix().leftCols(kGpOutputs);
  return (gamma_g.transpose() * gamma_g).ldlt().solve(gamma_g.transpose());
}

void fill_gp_input(const Eigen::Ref<const VectorXd>& x, const Eigen::Ref<const VectorXd>& u,
                   Eigen::Ref<Eigen::RowVectorXd> w) {
  w << x[1], x[2], x.tail<4>().transpose(), u.transpose();
}

}  // namespace

TrainingData generate_training_data(const DataOptions& o) {
  const double duration = double(o.samples) * kSamplingPeriod;
  const JointSpline spline = random_spline(o, duration);
  ZohPlant plant = make_plant(false);
  const Eigen::MatrixXd phi = zoh_state_matrix(), gamma = zoh_input_matrix(),
                        gamma_g_pinv = gp_output_pseudoinverse();
  // PD gains in acceleration units, ω = 7 rad/s, critically damped: the discrete loop under
  // ZOH has poles 0.61 and −0.25 (ω = 10 would put one on −1); the acceleration error of the
  // computed torque reaches ~10 rad/s² at the elbow, so the gains must be this stiff.
  const double kp = 49, kd = 14;
  TrainingData d;
  d.duration_s = spline.knot.back();
  d.states.resize(kStates, o.samples + 1);
  d.inputs.resize(kJoints, o.samples);
  d.reference.resize(kJoints, o.samples + 1);
  d.reference_acceleration.resize(kJoints, o.samples);
  d.gp_inputs.resize(o.samples, kGpInputs);
  d.gp_targets.resize(o.samples, kGpOutputs);
  VectorXd x = VectorXd::Zero(kStates), x_next(kStates);
  x.head<4>() = spline.points.front();  // at rest on the first point
  Vector4d qr, qdr, qddr;
  for (Index k = 0; k < o.samples; ++k) {
    spline.evaluate(double(k) * kSamplingPeriod, qr, qdr, qddr);
    const Vector4d q = x.head<4>(), qd = x.tail<4>();
    // Computed torque (35) at the measured state with the reference's acceleration fed
    // forward: τ = H(q)(q̈r + Kp(qr − q) + Kd(q̇r − q̇)) + h(q, q̇), i.e. this virtual input.
    const Vector4d u = qddr + kp * (qr - q) + kd * (qdr - qd);
    plant.step(double(k) * kSamplingPeriod, x, u, x_next);
    d.states.col(k) = x;
    d.inputs.col(k) = u;
    d.reference.col(k) = qr;
    d.reference_acceleration.col(k) = qddr;
    fill_gp_input(x, u, d.gp_inputs.row(k));
    d.gp_targets.row(k) = (gamma_g_pinv * (x_next - phi * x - gamma * u)).transpose();
    x.swap(x_next);
  }
  d.states.col(o.samples) = x;
  spline.evaluate(duration, qr, qdr, qddr);
  d.reference.col(o.samples) = qr;
  return d;
}

GpModel fit_gp_model(const TrainingData& data, const GpFitOptions& options) {
  FitSettings fit;
  fit.training.max_points = options.training_points;
  fit.training.min_noise_ratio = options.noise_floor;
  fit.dictionary.variance_threshold = options.variance_threshold;
  fit.dictionary.max_size = options.max_dictionary;
  return fit_model(data.gp_inputs, data.gp_targets, fit);
}

// ---------------------------------------------------------------------------------------------
// The problem.

namespace {

NominalDynamics double_integrators() {
  const Eigen::MatrixXd a = zoh_state_matrix(), b = zoh_input_matrix();
  return NominalDynamics(kStates, kJoints, [a, b](const auto& x, const auto& u, auto& xn) {
    using S = typename std::decay_t<decltype(x)>::Scalar;
    for (Index r = 0; r < kStates; ++r) {
      S v(0);
      for (Index c = 0; c < kStates; ++c)
        if (a(r, c) != 0) v += a(r, c) * x[c];
      for (Index c = 0; c < kJoints; ++c)
        if (b(r, c) != 0) v += b(r, c) * u[c];
      xn[r] = v;
    }
  });
}

}  // namespace

Eigen::MatrixXd ancillary_gain() {
  Eigen::VectorXd q(8);
  q << 1, 10, 100, 0.1, 1, 1, 1, 1;
  return dlqr(zoh_state_matrix(), zoh_input_matrix(), q.asDiagonal(),
              Eigen::MatrixXd::Identity(4, 4))
      .gain;
}

GpSystem make_system(std::shared_ptr<const GpModel> gp) {
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(kJoints, kStates);
  c.leftCols(4).setIdentity();
  if (!gp) {
    GpSystem system(double_integrators());
    system.set_output_matrix(c).set_feedback_gain(ancillary_gain());
    return system;
  }
  Eigen::MatrixXd selection = Eigen::MatrixXd::Zero(kGpInputs, kStates + kJoints);
  const Index picked[kGpInputs] = {1, 2, 4, 5, 6, 7, 8, 9, 10, 11};  // w = (q, q̇, u)
  for (Index i = 0; i < kGpInputs; ++i) selection(i, picked[i]) = 1;
  GpSystem system(double_integrators(), std::move(gp), zoh_input_matrix().leftCols(kGpOutputs),
                  selection);
  system.set_output_matrix(c).set_feedback_gain(ancillary_gain());
  return system;
}

MpcProblem make_problem(const GpSystem& system, const Settings& s) {
  MpcProblem problem(system, s.horizon);
  problem.set_weights(s.state_weight * Eigen::MatrixXd::Identity(4, 4),
                      s.input_weight * Eigen::MatrixXd::Identity(4, 4));
  problem.set_input_constraints(
      Polytope::box(VectorXd::Constant(4, -s.input_bound), VectorXd::Constant(4, s.input_bound)),
      s.input_probability);
  return problem;
}

// ---------------------------------------------------------------------------------------------
// Reference.

Vector3d reference_end_effector(double t) {
  const double omega = 2 * kPi / 8.75;
  const Vector3d centre(0.40, 0, 0.30), e1(0, 1, 0), e2 = Vector3d(0.3, 0, 1).normalized();
  return centre + 0.15 * std::cos(omega * t) * e1 + 0.10 * std::sin(omega * t) * e2;
}

Vector4d reference_joints(double t) { return inverse_kinematics(reference_end_effector(t), 0); }

Eigen::VectorXd initial_state() { return VectorXd::Zero(kStates); }

// ---------------------------------------------------------------------------------------------
// Controllers.

const std::vector<std::string>& controller_names() {
  static const std::vector<std::string> names = {"LTI-Oracle", "LTI", "NL-Taylor", "LPV-EM",
                                                 "LPV-EM-acc"};
  return names;
}

namespace {

Prediction predict(const GpSystem& system, MomentMethod method, const VectorXd& x0,
                   const Eigen::MatrixXd& plan) {
  Propagator propagator(system, plan.cols());
  Trajectory t = propagator.make_trajectory();
  propagator.propagate(method, x0, plan, t);
  const Index np = plan.cols();
  const Eigen::MatrixXd& k = system.feedback_gain();
  Prediction p;
  p.state_mean.resize(kStates, np + 1);
  p.state_std.resize(kStates, np + 1);
  p.input_mean = plan;
  p.input_std.resize(kJoints, np);
  for (Index i = 0; i <= np; ++i) {
    p.state_mean.col(i) = t.state_mean[std::size_t(i)];
    p.state_std.col(i) = t.state_cov[std::size_t(i)].diagonal().cwiseMax(0).cwiseSqrt();
    if (i < np)
      p.input_std.col(i) =
          (k * t.state_cov[std::size_t(i)] * k.transpose()).diagonal().cwiseMax(0).cwiseSqrt();
  }
  return p;
}

}  // namespace

LpvSettings lpv_settings(const Settings& s, bool accelerated, bool single_qp) {
  LpvSettings l;
  l.method = MomentMethod::exact;
  l.scheduling_tolerance = s.scheduling_tolerance;
  l.max_iterations = single_qp ? 1 : s.max_iterations;
  l.acceleration_iterations = accelerated ? s.acceleration_iterations : 0;
  l.acceleration_tolerance = s.acceleration_tolerance;
  l.em_mean_gradient = !single_qp && s.em_mean_gradient;
  return l;
}

NmpcSettings nmpc_settings(const Settings& s) {
  NmpcSettings n;
  n.method = MomentMethod::taylor;
  n.max_iterations = s.nmpc_max_iterations;
  n.hessian = s.nmpc_hessian;
  n.print_level = s.nmpc_print_level;
  n.tolerance = 1e-6;
  return n;
}

QarmRun run_controller(const std::string& name, const GpSystem& gp_system,
                       const GpSystem& lti_system, const Settings& s,
                       const ProgressCallback& progress) {
  const auto& names = controller_names();
  if (std::find(names.begin(), names.end(), name) == names.end())
    throw std::invalid_argument("unknown QArm controller '" + name + "'");
  const bool lti = name == "LTI-Oracle" || name == "LTI";
  const GpSystem& system = lti ? lti_system : gp_system;
  const MpcProblem problem = make_problem(system, s);
  ZohPlant plant = make_plant(name == "LTI-Oracle");

  ClosedLoopSettings loop;
  loop.steps = s.steps;
  loop.horizon = s.horizon;
  loop.k0 = s.k0;
  loop.output_matrix = system.output_matrix();
  loop.progress = progress;
  const ReferenceGenerator reference = [](Index k, Eigen::Ref<VectorXd> r) {
    r = reference_joints(double(k) * kSamplingPeriod);
  };

  QarmRun out;
  out.run.name = name;
  const VectorXd x0 = initial_state();
  if (name == "NL-Taylor") {
    NmpcController nmpc(problem, nmpc_settings(s));
    const Controller controller = [&](Index k, const VectorXd& x, const Eigen::MatrixXd& r) {
      const NmpcResult result = nmpc.step(x, r);
      const ControllerOutput o = controller_output(result);
      if (k == 0) out.first_prediction = predict(system, MomentMethod::taylor, x, result.plan);
      return o;
    };
    out.run.result = run_closed_loop(plant, controller, reference, x0, loop);
    return out;
  }
  const LpvSettings lpv_options = lpv_settings(s, name == "LPV-EM-acc", lti);
  // The default QP solver: Riccati where the mean gradient makes A(p) change, else condensing.
  LpvMpc lpv(problem, lpv_options);
  const Controller controller = [&](Index k, const VectorXd& x, const Eigen::MatrixXd& r) {
    const LpvResult& result = lpv.step(x, r);
    const ControllerOutput o = controller_output(result);
    out.scheduling.difference.push_back(result.scheduling_difference);
    out.scheduling.accelerated.push_back(result.accelerated);
    if (k == 0 && !lti) out.first_prediction = predict(system, MomentMethod::exact, x, result.plan);
    return o;
  };
  out.run.result = run_closed_loop(plant, controller, reference, x0, loop);
  return out;
}

}  // namespace gpmpc::examples::qarm
