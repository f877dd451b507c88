// The QArm example's training data and GPs (see qarm_data.hpp).
#include "qarm/qarm_data.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "gpmpc/gp/fit.hpp"

namespace gpmpc::examples::qarm {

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

JointSpline random_spline(const DataSettings& o, double duration) {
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

TrainingData generate_training_data(const DataSettings& o) {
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

GpModel fit_gp_model(const TrainingData& data, const GpFitSettings& options) {
  FitSettings fit;
  fit.training.max_points = options.training_points;
  fit.training.min_noise_ratio = options.noise_floor;
  fit.dictionary.variance_threshold = options.variance_threshold;
  // The variance rule alone, which the example's sizes and results are stated for.
  fit.dictionary.accuracy_tolerance = std::numeric_limits<double>::infinity();
  fit.dictionary_sizes.assign(options.dictionary_sizes.begin(), options.dictionary_sizes.end());
  if (options.sparse) {
    SparseFitSettings sparse;
    sparse.approximation = *options.sparse;
    fit.sparse = sparse;
    fit.dictionary_sizes.assign(options.inducing_sizes.begin(), options.inducing_sizes.end());
  }
  return fit_model(data.gp_inputs, data.gp_targets, fit);
}

}  // namespace gpmpc::examples::qarm
