// Tests of the QArm example: the rigid-body model (KDL), the plant, the mismatch measures, the
// training data, and short closed loops. The data test uses 1500 samples instead of 5000; the
// LPV test fits its hyperparameters on 500 points instead of 1000 so that the suite stays short.
#include "qarm/qarm.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>
#include <string>

namespace {

using namespace gpmpc;
using namespace gpmpc::examples::qarm;

Vector4d random_pose(std::mt19937_64& rng) {
  const JointLimits lim = joint_limits();
  std::uniform_real_distribution<double> unit(0, 1);
  Vector4d q;
  for (Index k = 0; k < 4; ++k) q[k] = lim.lower[k] + (lim.upper[k] - lim.lower[k]) * unit(rng);
  return q;
}

TEST(QarmModel, MassMatrixIsSymmetricPositiveDefinite) {
  std::mt19937_64 rng(1);
  for (const ArmParameters& p : {nominal_parameters(), true_parameters()}) {
    const ArmDynamics arm(p);
    for (int s = 0; s < 200; ++s) {
      const Matrix4d h = arm.mass_matrix(random_pose(rng));
      EXPECT_LT((h - h.transpose()).cwiseAbs().maxCoeff(), 1e-14);
      // The smallest eigenvalue is the wrist's axial inertia scale (~6e-4 kg·m²).
      EXPECT_GT(Eigen::SelfAdjointEigenSolver<Matrix4d>(h).eigenvalues().minCoeff(), 1e-4);
    }
  }
}

// Without torque or friction the arm conserves E = ½q̇ᵀHq̇ + V(q). RK4 with h = 1 ms has a
// global error O(h⁴) ≈ 1e-12 times the fifth derivative scale of a motion whose joint rates
// reach a few rad/s; a relative drift below 1e-8 over 1 s leaves margin, while a wrong sign
// of gravity, a misplaced centre of mass or a mismatched inertia gives drifts of order 1.
TEST(QarmModel, EnergyIsConservedWithoutTorque) {
  const ArmDynamics arm(true_parameters());
  Eigen::Matrix<double, 8, 1> x;
  x << 0.3, 0.5, -0.2, 0.1, 0.2, -0.3, 0.4, 0.5;
  auto rate = [&](const Eigen::Matrix<double, 8, 1>& s) {
    Eigen::Matrix<double, 8, 1> d;
    d << s.tail<4>(), arm.acceleration(s.head<4>(), s.tail<4>(), Vector4d::Zero());
    return d;
  };
  auto energy = [&](const Eigen::Matrix<double, 8, 1>& s) {
    return arm.kinetic_energy(s.head<4>(), s.tail<4>()) + arm.potential_energy(s.head<4>());
  };
  const double e0 = energy(x), h = 1e-3;
  for (int i = 0; i < 1000; ++i) {
    const auto k1 = rate(x), k2 = rate(x + h / 2 * k1), k3 = rate(x + h / 2 * k2),
               k4 = rate(x + h * k3);
    x += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
  }
  EXPECT_GT((x.head<4>() - Eigen::Vector4d(0.3, 0.5, -0.2, 0.1)).norm(), 0.1);  // it moved
  EXPECT_LT(std::abs(energy(x) - e0) / std::abs(e0), 1e-8);
}

TEST(QarmModel, KinematicsMatchKdlAndInvert) {
  const ArmDynamics arm(nominal_parameters());
  EXPECT_LT((arm.end_effector(Vector4d::Zero()) - Vector3d(0.45, 0, 0.49)).norm(), 1e-6);
  std::mt19937_64 rng(2);
  for (int s = 0; s < 100; ++s) {
    Vector4d q = random_pose(rng);
    q[2] = std::clamp(q[2], -1.2, 1.2);  // keep to the elbow-up branch that IK returns
    EXPECT_LT((forward_kinematics(q) - arm.end_effector(q)).norm(), 1e-12);
    const Vector4d back = inverse_kinematics(forward_kinematics(q), q[3]);
    EXPECT_LT((forward_kinematics(back) - forward_kinematics(q)).norm(), 1e-9);
  }
}

TEST(QarmModel, OraclePlantIsTheDoubleIntegrator) {
  ZohPlant plant = make_plant(/*oracle=*/true);
  VectorXd x(8), next(8), u(4);
  x << 0.3, 0.5, -0.2, 0.1, 0.2, -0.3, 0.4, 0.5;
  u << 1, -1, 0.5, 2;
  plant.step(0, x, u, next);
  const VectorXd expected = zoh_state_matrix() * x + zoh_input_matrix() * u;
  EXPECT_LT((next - expected).cwiseAbs().maxCoeff(), 1e-10);
}

// The paper's (39a) 0.2249 and (39b) 0.2584; our perturbation is tuned to within ±0.02.
TEST(QarmModel, MismatchMeasuresInRange) {
  const Mismatch m = mismatch_measures(41, 5000);
  EXPECT_NEAR(m.mass_matrix, 0.22, 0.02);
  EXPECT_NEAR(m.bias, 0.26, 0.02);
}

TEST(QarmModel, ReferenceIsReachableAndSlow) {
  const JointLimits lim = joint_limits();
  for (int k = 0; k <= 175; ++k) {
    const Vector4d q = reference_joints(0.1 * k);
    EXPECT_TRUE(((q - lim.lower).array() > 0).all() && ((lim.upper - q).array() > 0).all());
    EXPECT_LT((forward_kinematics(q) - reference_end_effector(0.1 * k)).norm(), 1e-9);
    const Vector4d rate = (reference_joints(0.1 * k + 1e-4) - q) / 1e-4;
    EXPECT_LT(rate.cwiseAbs().maxCoeff(), 0.5 * lim.speed);
  }
}

DataSettings small_data() {
  DataSettings o;
  o.samples = 1500;
  o.waypoints = 37;  // the paper's density, 121 points per 5000 samples
  return o;
}

TEST(QarmData, RespectsTheLimits) {
  const TrainingData d = generate_training_data(small_data());
  const JointLimits lim = joint_limits();
  ASSERT_TRUE(d.states.allFinite());
  for (Index k = 0; k < d.states.cols(); ++k) {
    const Vector4d q = d.states.col(k).head<4>(), qd = d.states.col(k).tail<4>();
    EXPECT_TRUE(((q - lim.lower).array() >= 0).all() && ((lim.upper - q).array() >= 0).all())
        << "sample " << k << ": q = " << q.transpose();
    EXPECT_LE(qd.cwiseAbs().maxCoeff(), lim.speed) << "sample " << k;
  }
  EXPECT_LE(d.reference_acceleration.cwiseAbs().maxCoeff(), lim.acceleration);
  // The samples cover the first N·Ts of the spline (which is timed by the limits).
  EXPECT_GE(d.duration_s, 150.0 - 1e-9);
  // The targets are the acceleration errors: they must be there (not zero) and bounded.
  EXPECT_GT(d.gp_targets.col(2).cwiseAbs().maxCoeff(), 0.1);
  EXPECT_TRUE(d.gp_targets.allFinite());
}

TEST(QarmClosedLoop, LtiOracleTracksFarBetterThanLti) {
  Settings s;
  s.steps = 30;
  const GpSystem lti = make_system(nullptr);
  const QarmRun oracle = run_controller("LTI-Oracle", lti, lti, s);
  const QarmRun plain = run_controller("LTI", lti, lti, s);
  const double e_oracle = oracle.run.result.metrics.tracking_error_max;
  const double e_lti = plain.run.result.metrics.tracking_error_max;
  EXPECT_LT(e_oracle, 0.01);
  EXPECT_GT(e_lti, 10 * e_oracle);
}

// At the paper's pu = 95.45 %, with this test's quicker fit (hyperparameters on 500 points):
// the back-off of the input box grows with Σx along the horizon beyond the box's half-width,
// and the capped tightening (ChanceConstraint::backoff_cap) keeps every QP feasible, so no
// step falls back.
std::shared_ptr<const GpModel> quick_model() {
  static const auto model = [] {
    const TrainingData d = generate_training_data();  // the full 5000 samples take ~1 s
    GpFitSettings fit;
    fit.training_points = 500;  // hyperparameters on 500 points instead of 1000 (~2 s)
    return std::make_shared<const GpModel>(fit_gp_model(d, fit));
  }();
  return model;
}

TEST(QarmClosedLoop, LpvEmBeatsLtiAtThePapersInputProbability) {
  const auto model = quick_model();
  Settings s;
  s.steps = 30;
  s.input_probability = 0.9545;
  const GpSystem gp = make_system(model), lti = make_system(nullptr);
  const QarmRun lpv = run_controller("LPV-EM-acc", gp, lti, s);
  const QarmRun plain = run_controller("LTI", gp, lti, s);
  EXPECT_EQ(lpv.run.result.metrics.controller_failures, 0);
  // Over steps 20..29: LPV-EM ~0.016 against LTI's 0.21 when it was written.
  EXPECT_LT(lpv.run.result.metrics.tracking_error_max, plain.run.result.metrics.tracking_error_max);
}

// The GP model of the example's defaults (5000 samples, hyperparameters on 1000 points), fitted
// once for the tests that need the program's own model.
std::shared_ptr<const GpModel> example_model() {
  static const auto model =
      std::make_shared<const GpModel>(fit_gp_model(generate_training_data(), GpFitSettings{}));
  return model;
}

// The reference window r(1..Np) of the first step, as the closed loop hands it over.
Eigen::MatrixXd first_reference(Index horizon) {
  Eigen::MatrixXd r(4, horizon);
  for (Index i = 1; i <= horizon; ++i) r.col(i - 1) = reference_joints(double(i) * kSamplingPeriod);
  return r;
}

// The first step of the LPV rows at k = 0 with the program's model and settings, from either
// cold start: the arm at rest away from the path's start, where the first QP, linearised at
// rest, predicts a plan whose simulation is worse than doing nothing (the rest-scheduling
// retry of LpvMpc takes over). The nominal LTI plan's simulation with the GP is also worse
// than the zero plan's, so ColdStart::nominal_plan keeps (28) here.
TEST(QarmClosedLoop, LpvColdStartDoesNotFallBack) {
  const Settings s;
  const GpSystem gp = make_system(example_model());
  const MpcProblem problem = make_problem(gp, s);
  for (const bool accelerated : {false, true})
    for (const ColdStart start : {ColdStart::rest, ColdStart::nominal_plan}) {
      LpvSettings settings = lpv_settings(s, accelerated ? "LPV-EM-acc" : "LPV-EM");
      settings.cold_start = start;
      LpvMpc lpv(problem, settings);
      const LpvResult& r = lpv.step(initial_state(), first_reference(s.horizon));
      SCOPED_TRACE(std::string(accelerated ? "LPV-EM-acc" : "LPV-EM") +
                   (start == ColdStart::rest ? ", rest" : ", nominal plan") + ": " +
                   to_string(r.status) + " (QP " + qp::to_string(r.qp_status) + ")");
      EXPECT_EQ(r.status, LpvStatus::converged);
      EXPECT_FALSE(r.nominal_start);
      EXPECT_TRUE(std::isfinite(r.merit));
      // The plan keeps the arm inside its joint range over the horizon.
      const JointLimits lim = joint_limits();
      for (const VectorXd& x : lpv.prediction().state_mean) {
        EXPECT_TRUE(((x.head<4>() - lim.lower).array() > 0).all());
        EXPECT_TRUE(((lim.upper - x.head<4>()).array() > 0).all());
      }
    }
}

// Without a GP the nominal model's plan is the first QP's plan of (28): ColdStart::nominal_plan
// starts from it, and the iteration converges at once to the same plan as (28)'s.
TEST(QarmClosedLoop, NominalPlanStartOfTheLtiModelIsItsFixedPoint) {
  Settings s;
  s.input_probability = 0.5;
  const GpSystem lti = make_system(nullptr);
  const MpcProblem problem = make_problem(lti, s);
  LpvSettings settings = lpv_settings(s, "LPV-EM");
  LpvMpc rest(problem, settings);
  settings.cold_start = ColdStart::nominal_plan;
  LpvMpc nominal(problem, settings);
  const Eigen::MatrixXd reference = first_reference(s.horizon);
  const Eigen::MatrixXd rest_plan = rest.step(initial_state(), reference).plan;
  const LpvResult& r = nominal.step(initial_state(), reference);
  EXPECT_TRUE(r.nominal_start);
  EXPECT_EQ(r.status, LpvStatus::converged);
  EXPECT_EQ(r.iterations, 1);
  EXPECT_LT((r.plan - rest_plan).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_GT(rest_plan.cwiseAbs().maxCoeff(), 0.1);  // the plan moves the arm
}

TEST(QarmModel, JointLimitConstraintsAreThePositionLimits) {
  const Polytope p = joint_limit_constraints();
  const JointLimits lim = joint_limits();
  ASSERT_EQ(p.rows(), 8);
  ASSERT_EQ(p.dim(), kStates);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> speed(-3, 3);
  for (int s = 0; s < 200; ++s) {  // inside the limits ⇔ every row holds
    VectorXd x(kStates);
    x.head<4>() = random_pose(rng) * 1.2;  // some poses beyond the limits
    for (Index j = 4; j < kStates; ++j) x[j] = speed(rng);
    const bool inside = ((x.head<4>() - lim.lower).array() >= 0).all() &&
                        ((lim.upper - x.head<4>()).array() >= 0).all();
    EXPECT_EQ(inside, ((p.normals * x - p.bounds).array() <= 0).all());
  }
  ClosedLoopLog log;
  log.states = Eigen::MatrixXd::Zero(kStates, 3);
  log.states(1, 1) = lim.upper[1] + 0.25;
  log.states(2, 2) = lim.lower[2] - 0.5;
  const JointLimitViolation v = joint_limit_violation(log);
  EXPECT_EQ(v.steps, 2);
  EXPECT_NEAR(v.maximum, 0.5, 1e-12);
  // A prediction's ±2σ margin: q2 at 0.1 below its upper limit with σ = 0.2 is 0.3 outside.
  Prediction pred;
  pred.state_mean = Eigen::MatrixXd::Zero(kStates, 2);
  pred.state_std = Eigen::MatrixXd::Zero(kStates, 2);
  pred.state_mean(1, 1) = lim.upper[1] - 0.1;
  pred.state_std(1, 1) = 0.2;
  EXPECT_NEAR(prediction_limit_margin(pred, 2), -0.3, 1e-12);
  EXPECT_NEAR(prediction_limit_margin(pred, 0), 0.1, 1e-12);
}

// --joint-limits at the paper's pu: LPV-EM-acc, LPV-EM-RTI and LTI over the short loop,
// NL-Taylor (Ipopt, slow) over its cold step and the first warm ones. No step falls back, the arm
// stays inside its limits, and the GP controllers' predictions at k = 0 keep the joints within the
// limits at ±2σ (the tightening of px = 0.95 over 8 rows is 2.5σ where the back-off is not capped).
TEST(QarmClosedLoop, JointLimitsHoldWithoutFallback) {
  const GpSystem gp = make_system(quick_model()), lti = make_system(nullptr);
  for (const std::string name : {"LPV-EM-acc", "LPV-EM-RTI", "NL-Taylor", "LTI"}) {
    SCOPED_TRACE(name);
    Settings s;
    s.steps = name == "NL-Taylor" ? 10 : 30;
    s.joint_limits = true;
    const QarmRun run = run_controller(name, gp, lti, s);
    EXPECT_EQ(run.run.result.metrics.controller_failures, 0);
    EXPECT_EQ(joint_limit_violation(run.run.result.log).steps, 0);
    const Prediction& p = run.first_prediction;
    EXPECT_EQ(p.state_mean.cols(), name == "LTI" ? 0 : s.horizon + 1);
    EXPECT_GE(prediction_limit_margin(p, 2), 0);
  }
}

}  // namespace
