// The Van der Pol example: the friction model, the data, and a shortened closed loop in which
// LPV-EM and NL-EM both track the reference and agree.
#include "vanderpol/vanderpol.hpp"

#include <gtest/gtest.h>

#include <iostream>
#include <memory>

#include "common/closed_loop_expectations.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/nmpc.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"

namespace gpmpc::examples::vanderpol {
namespace {

// The example's prediction model, with the GP fitted on the example's own data set.
GpSystem example_system(const Settings& settings) {
  const TrainingData data =
      make_training_data(settings.training_points, settings.noise_variance, settings.seed);
  return make_system(std::make_shared<const GpModel>(fit_friction_model(data)),
                     settings.sampling_period);
}

TEST(VanDerPolExample, FrictionOpposesMotionAndIsOdd) {
  for (double v : {0.01, 0.1, 0.4, 1.0, 3.0}) {
    EXPECT_LT(friction(v), 0.0) << v;
    EXPECT_DOUBLE_EQ(friction(-v), -friction(v)) << v;
  }
  EXPECT_EQ(friction(0.0), 0.0);
  // The Stribeck dip: beyond break-away the friction weakens before viscosity takes over.
  EXPECT_GT(std::abs(friction(0.25)), std::abs(friction(1.0)));
  EXPECT_GT(std::abs(friction(3.0)), std::abs(friction(1.0)));
}

TEST(VanDerPolExample, TrainingDataIsSeededAndNoisy) {
  const TrainingData a = make_training_data(400, 0.36, 7), b = make_training_data(400, 0.36, 7);
  EXPECT_EQ(a.velocity, b.velocity);
  EXPECT_EQ(a.target, b.target);
  // The residuals are N(0, 0.36): their sample variance lies within 5 standard errors
  // (sd of a sample variance = σ²·sqrt(2/(n−1))).
  double ss = 0;
  for (Index j = 0; j < a.velocity.size(); ++j) {
    const double e = a.target[j] - friction(a.velocity[j]);
    ss += e * e;
  }
  const double variance = ss / 400.0, se = 0.36 * std::sqrt(2.0 / 399.0);
  EXPECT_NEAR(variance, 0.36, 5 * se);
  EXPECT_LE(a.velocity.cwiseAbs().maxCoeff(), 3.0 + 5 * 0.3);
}

TEST(VanDerPolExample, ReferenceVelocityIsThePositionDerivative) {
  for (double t : {0.0, 1.3, 4.2, 6.9}) {
    const double h = 1e-6;
    const double fd = (reference_at(t + h)[0] - reference_at(t - h)[0]) / (2 * h);
    EXPECT_NEAR(reference_at(t)[1], fd, 1e-7) << t;
  }
  EXPECT_LT((reference_at(7.0) - reference_at(0.0)).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(VanDerPolExample, LpvEmWithTheMeanGradientConvergesToTheNlEmSolution) {
  // With ∂μEM/∂μw in A(p), a fixed point of Algorithm 1 is stationary for (22) without trace
  // terms except for one term: the dependence of μEM on Σx, which moves with U. NL-EM
  // (variance cost off, the example's default) has that term too. One step from x(0) = r(0),
  // both solved tightly: the plans differ only through that O(Σx) term. The paper's
  // embedding (14) also freezes the GP's dependence on μx and stops measurably farther away.
  Settings settings;
  const GpSystem system = example_system(settings);
  const MpcProblem problem = make_problem(system, settings);
  MatrixXd reference(2, settings.horizon);
  for (Index i = 0; i < settings.horizon; ++i)
    reference.col(i) = reference_at(settings.sampling_period * double(i + 1));
  const VectorXd x0 = reference_at(0.0);

  LpvSettings lpv_settings;
  lpv_settings.scheduling_tolerance = 1e-10;
  lpv_settings.max_iterations = 50;
  lpv_settings.em_mean_gradient = true;
  LpvMpc lpv(problem, lpv_settings, std::make_unique<qp::RiccatiSolver>());
  const LpvResult newton = lpv.step(x0, reference);
  ASSERT_EQ(newton.status, LpvStatus::converged);
  lpv_settings.em_mean_gradient = false;
  LpvMpc lpv14(problem, lpv_settings, std::make_unique<qp::RiccatiSolver>());
  const LpvResult plain = lpv14.step(x0, reference);
  ASSERT_EQ(plain.status, LpvStatus::converged);

  NmpcSettings nl;
  nl.hessian = NmpcHessian::gauss_newton;
  nl.tolerance = 1e-10;
  NmpcController nmpc(problem, nl);
  const NmpcResult ref = nmpc.step(x0, reference);
  ASSERT_EQ(ref.status, NmpcStatus::success) << ref.solver_message;

  const double scale = ref.plan.cwiseAbs().maxCoeff();
  const double newton_gap = (newton.plan - ref.plan).cwiseAbs().maxCoeff() / scale;
  const double plain_gap = (plain.plan - ref.plan).cwiseAbs().maxCoeff() / scale;
  // Measured 1.9e-5 (with (14): 8.3e-4). The solvers' own errors (Ipopt's tol 1e-10, εp =
  // 1e-10) are far smaller; what remains is the Σx term, which vanishes with Σx (≤ 1e-2 along
  // this horizon, checked). 1e-4 keeps a margin of five over the measurement.
  double sigma_max = 0;
  for (const MatrixXd& cov : lpv.prediction().state_cov)
    sigma_max = std::max(sigma_max, cov.maxCoeff());
  EXPECT_LT(sigma_max, 1e-2);
  EXPECT_LT(newton_gap, 1e-4);
  EXPECT_GT(plain_gap, 10 * newton_gap);  // the two fixed points differ measurably
  std::cout << "relative plan gap to NL-EM: with the mean gradient " << newton_gap << " ("
            << newton.iterations << " QPs), with (14) " << plain_gap << " (" << plain.iterations
            << " QPs); max Σx entry " << sigma_max << "\n";
}

// A shortened closed loop (100 steps = 2 s, through the fastest part of the reference) with
// the example's own GP, problem and controller settings. One test, so that the two loops run
// once (ctest runs every test case in its own process).
TEST(VanDerPolExample, ShortClosedLoopLpvEmTracksAndAgreesWithNlEm) {
  Settings settings;
  settings.steps = 100;
  const GpSystem system = example_system(settings);
  const MpcProblem problem = make_problem(system, settings);
  const ControllerRun lpv = run_controller("LPV-EM", problem, settings);
  const ControllerRun nl = run_controller("NL-EM", problem, settings);

  for (const ControllerRun* run : {&lpv, &nl}) {
    SCOPED_TRACE(run->name);
    const ClosedLoopMetrics& m = run->result.metrics;
    EXPECT_TRUE(run->result.log.completed);
    EXPECT_EQ(m.steps, settings.steps);
    EXPECT_EQ(m.controller_failures, 0);
    // Tracking. Left alone, the oscillator leaves the reference by more than 1 within these
    // 2 s (the friction alone decelerates it by ≈ 2 at the reference's speed). Controlled, the
    // error comes from the GP's friction error e (≈ 0.5 at worst where the data are sparse),
    // which acts as an unmodelled force: its effect on the position over the closed-loop
    // response time τ (≈ 0.2 s for Q/R = 10⁵) is ≈ e·τ²/2 = 0.01; 0.1 leaves a factor of ten.
    EXPECT_LT(m.tracking_error_max, 0.1);
  }
  // Agreement. With the trace terms out of the cost (the example's default) both minimise the
  // same cost over the same model, so they differ only by where they stop: LPV-EM when the
  // scheduling moves by less than εp = 1e-3, Ipopt at its tolerance. A scheduling change of
  // εp moves the plan by O(εp) relative to its size: 1 % on the tracking error and 1 % of the
  // input range are ten times that, and the measured differences are below 0.1 %.
  const double e_lpv = lpv.result.metrics.tracking_error_max;
  const double e_nl = nl.result.metrics.tracking_error_max;
  EXPECT_LT(std::abs(e_lpv - e_nl), 0.01 * e_nl);
  const double input_range = nl.result.log.inputs.maxCoeff() - nl.result.log.inputs.minCoeff();
  EXPECT_LT((lpv.result.log.inputs - nl.result.log.inputs).cwiseAbs().maxCoeff(),
            0.01 * input_range);
}

// The real-time iteration (one QP per step from the shifted plan, the paper's Remark 2) tracks
// as LPV-EM does. 200 steps (4 s) take the loop through the reference's fastest part twice;
// an RTI that applied the shifted plan whenever its QP step raised the merit drifted off the
// reference from about step 150 on (error > 0.2 by step 160). 10 % is the examples' target for
// the row.
TEST(VanDerPolExample, ShortClosedLoopRealTimeIterationTracksAsLpvEm) {
  Settings settings;
  settings.steps = 200;
  const GpSystem system = example_system(settings);
  const MpcProblem problem = make_problem(system, settings);
  const ControllerRun lpv = run_controller("LPV-EM", problem, settings);
  const ControllerRun rti = run_controller("LPV-EM-RTI", problem, settings);
  EXPECT_EQ(rti.result.metrics.controller_failures, 0);
  // The cold first step iterates (its rest scheduling is not a converged plan), then one QP.
  const std::vector<int>& iterations = rti.result.log.iterations;
  EXPECT_GT(iterations.front(), 1);
  EXPECT_LE(iterations.front(), settings.max_iterations);
  for (std::size_t k = 1; k < iterations.size(); ++k) ASSERT_EQ(iterations[k], 1) << "step " << k;
  EXPECT_LE(rti.result.metrics.tracking_error_max, 1.1 * lpv.result.metrics.tracking_error_max);
}

// A 4 s horizon (Np = 200, four times the example's): LPV-EM converges on at least 99 % of the
// steps and tracks within 10 % of NL-EM. NL-EM at Np = 200 is slow, so the CI-sized test
// compares with NL-EM at the example's Np = 50; the heavy test runs both at Np = 200.
void expect_long_horizon_lpv_em_converges_and_tracks_like_nl_em(Index steps, Index nl_horizon) {
  Settings settings;
  settings.horizon = 200;
  settings.steps = steps;
  const GpSystem system = example_system(settings);
  const MpcProblem problem = make_problem(system, settings);
  const ControllerRun lpv = run_controller("LPV-EM", problem, settings);
  Settings nl_settings = settings;
  nl_settings.horizon = nl_horizon;
  const MpcProblem nl_problem = make_problem(system, nl_settings);
  const ControllerRun nl = run_controller("NL-EM", nl_problem, nl_settings);
  expect_converges_and_tracks_like(lpv.result.metrics, nl.result.metrics, steps);
}

// CI-sized: the first 2 s, NL-EM at Np = 50.
TEST(VanDerPolExample, LongHorizonLpvEmConvergesAndTracksLikeNlEm) {
  expect_long_horizon_lpv_em_converges_and_tracks_like_nl_em(100, 50);
}

// The example's full 700 steps (heavy: run by the ctest test vanderpol_long_horizon_full_run).
TEST(VanDerPolExample, DISABLED_LongHorizonFullLoopLpvEmConvergesAndTracksLikeNlEm) {
  expect_long_horizon_lpv_em_converges_and_tracks_like_nl_em(700, 200);
}

}  // namespace
}  // namespace gpmpc::examples::vanderpol
