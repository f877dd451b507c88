// Closed loop (sim/): RK4 zero-order-hold integration, the runner with LPV-MPC, metrics, CSV
// round trip, and rejection of non-finite controller outputs. The runner with the Ipopt NMPC
// is in sim_nmpc_test.cpp.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <unsupported/Eigen/MatrixFunctions>

#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/sim/closed_loop.hpp"
#include "gpmpc/sim/lpv_mpc_adapter.hpp"
#include "gpmpc/sim/plant.hpp"
#include "support/mpc_setups.hpp"
#include "support/vanderpol_loop.hpp"

namespace gpmpc {
namespace {
using namespace gpmpc::test;

// ẋ = A x + B u, a damped oscillator with spectral radius ρ(A) = √2.
const MatrixXd kA = (MatrixXd(2, 2) << 0.0, 1.0, -2.0, -0.3).finished();
const MatrixXd kB = (MatrixXd(2, 1) << 0.0, 1.0).finished();

ZohPlant linear_plant(const MatrixXd& a, const MatrixXd& b, double ts, int substeps) {
  return ZohPlant(
      a.rows(), b.cols(),
      [a, b](double, const VectorXd& x, const VectorXd& u, VectorXd& xdot) {
        xdot.noalias() = a * x;
        xdot.noalias() += b * u;
      },
      ts, substeps);
}

// Exact ZOH discretisation: exp([A B; 0 0]·Ts) = [Ad Bd; 0 I].
void exact_zoh(const MatrixXd& a, const MatrixXd& b, double ts, MatrixXd& ad, MatrixXd& bd) {
  const Index nx = a.rows(), nu = b.cols();
  MatrixXd m = MatrixXd::Zero(nx + nu, nx + nu);
  m.topLeftCorner(nx, nx) = a * ts;
  m.topRightCorner(nx, nu) = b * ts;
  const MatrixXd e = m.exp();
  ad = e.topLeftCorner(nx, nx);
  bd = e.topRightCorner(nx, nu);
}

TEST(ZohPlant, Rk4ConvergesToTheExactDiscretisationAtFourthOrder) {
  const double ts = 0.5;
  const VectorXd x0 = (VectorXd(2) << 1.0, -0.5).finished();
  const VectorXd u = VectorXd::Constant(1, 0.7);
  MatrixXd ad, bd;
  exact_zoh(kA, kB, ts, ad, bd);
  const VectorXd exact = ad * x0 + bd * u;
  std::vector<double> err;
  for (int m : {2, 4, 8, 16}) {
    ZohPlant plant = linear_plant(kA, kB, ts, m);
    VectorXd x;
    plant.step(0.0, x0, u, x);
    err.push_back((x - exact).norm());
  }
  // For a linear system one RK4 step is the degree-4 Taylor polynomial of exp(hM), M the
  // augmented matrix: the global error is e(h) = c·h⁴·(1 + O(hρ/5)), ρ = ρ(M) = √2, so halving
  // h divides it by 16·(1 + O(hρ/5)); the last ratio has h = Ts/8, hρ/5 ≈ 0.018, the first
  // h = Ts/2, hρ/5 ≈ 0.07. Rounding (~1e-16) is far below the smallest error (~1e-8).
  ASSERT_GT(err.back(), 1e-12);
  for (std::size_t i = 0; i + 1 < err.size(); ++i) {
    const double h = ts / double(2 << i);
    const double ratio = err[i] / err[i + 1];
    EXPECT_NEAR(ratio, 16.0, 16.0 * 2.0 * h * std::sqrt(2.0) / 5.0) << "m = " << (2 << i);
  }
}

TEST(ZohPlant, Rk4IsTheFourthOrderTaylorPolynomialPerSubstep) {
  // Independent reconstruction of m RK4 substeps on ż = M z, z = (x, u): T4(hM)^m.
  const double ts = 0.3;
  const int m = 3;
  const double h = ts / m;
  MatrixXd mm = MatrixXd::Zero(3, 3);
  mm.topLeftCorner(2, 2) = kA;
  mm.topRightCorner(2, 1) = kB;
  MatrixXd t4 = MatrixXd::Identity(3, 3), term = MatrixXd::Identity(3, 3);
  for (int j = 1; j <= 4; ++j) {
    term = term * (h * mm) / double(j);
    t4 += term;
  }
  MatrixXd power = MatrixXd::Identity(3, 3);
  for (int s = 0; s < m; ++s) power = t4 * power;
  const VectorXd z0 = (VectorXd(3) << 0.3, 1.2, -0.4).finished();
  const VectorXd expected = (power * z0).head(2);
  ZohPlant plant = linear_plant(kA, kB, ts, m);
  VectorXd x;
  plant.step(0.0, z0.head(2), z0.tail(1), x);
  EXPECT_TRUE(eigen_mismatch(x, expected, 1e-14).empty()) << eigen_mismatch(x, expected, 1e-14);
}

TEST(ZohPlant, PassesTheTimeOfEachStage) {
  // ẋ = 3t²: RK4 reduces to Simpson's rule, exact for cubics, so x(t0+Ts) − x(t0) is
  // (t0+Ts)³ − t0³ to rounding — only if every stage gets its own time.
  ZohPlant plant(
      1, 0, [](double t, const VectorXd&, const VectorXd&, VectorXd& xdot) { xdot[0] = 3 * t * t; },
      0.4, 1);
  VectorXd x;
  plant.step(1.0, VectorXd::Zero(1), VectorXd(0), x);
  EXPECT_NEAR(x[0], std::pow(1.4, 3) - 1.0, 1e-14);
}

TEST(ZohPlant, RejectsBadArguments) {
  auto f = [](double, const VectorXd&, const VectorXd&, VectorXd& xdot) { xdot.setZero(); };
  EXPECT_THROW(ZohPlant(0, 1, f, 0.1), std::invalid_argument);
  EXPECT_THROW(ZohPlant(1, 1, f, 0.0), std::invalid_argument);
  EXPECT_THROW(ZohPlant(1, 1, f, 0.1, 0), std::invalid_argument);
  EXPECT_THROW(ZohPlant(1, 1, nullptr, 0.1), std::invalid_argument);
  ZohPlant p(1, 1, f, 0.1);
  VectorXd x;
  EXPECT_THROW(p.step(0.0, VectorXd::Zero(2), VectorXd::Zero(1), x), std::invalid_argument);
}

// Double integrator q̈ = u sampled at Ts = 0.1: the exact ZOH model is x+ = A x + B u below,
// and RK4 integrates the nilpotent continuous system exactly (to rounding).
struct DoubleIntegrator {
  double ts = 0.1;
  MatrixXd a{(MatrixXd(2, 2) << 1.0, 0.1, 0.0, 1.0).finished()};
  MatrixXd b{(MatrixXd(2, 1) << 0.005, 0.1).finished()};
  Index np = 20;
  GpSystem system{linear_dynamics(a, b)};
  MpcProblem problem{system, np};
  MatrixXd q{(MatrixXd(2, 2) << 10.0, 0.0, 0.0, 1.0).finished()};
  MatrixXd r{MatrixXd::Constant(1, 1, 0.1)};
  DoubleIntegrator() { problem.set_weights(q, r); }
  ZohPlant plant() const {
    return ZohPlant(
        2, 1,
        [](double, const VectorXd& x, const VectorXd& u, VectorXd& xdot) {
          xdot[0] = x[1];
          xdot[1] = u[0];
        },
        ts, 4);
  }
};

TEST(ClosedLoop, HorizonAndOutputMatrixComeFromTheController) {
  DoubleIntegrator d;
  LpvMpc lpv(d.problem);
  const Controller controller = make_controller(lpv);
  EXPECT_EQ(controller.horizon(), d.np);
  EXPECT_EQ(controller.output_matrix(), d.problem.system().output_matrix());
  ZohPlant plant = d.plant();
  ClosedLoopSettings s;  // neither horizon nor C given
  s.steps = 5;
  auto reference = [](Index, Eigen::Ref<VectorXd> r) { r << 1.0, 0.0; };
  const ClosedLoopResult res = run_closed_loop(plant, controller, reference, VectorXd::Zero(2), s);
  ASSERT_EQ(res.log.steps(), 5);
  for (Index k = 0; k < 5; ++k) EXPECT_TRUE(res.log.ok[std::size_t(k)]) << res.log.status[0];
}

TEST(ClosedLoop, UnknownOrMismatchedHorizonAndOutputMatrixAreSetupErrors) {
  DoubleIntegrator d;
  LpvMpc lpv(d.problem);
  ZohPlant plant = d.plant();
  auto reference = [](Index, Eigen::Ref<VectorXd> r) { r << 1.0, 0.0; };
  auto message = [&](const Controller& c, const ClosedLoopSettings& s) {
    try {
      run_closed_loop(plant, c, reference, VectorXd::Zero(2), s);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  ClosedLoopSettings s;
  s.steps = 3;
  const Controller plain = [](Index, const VectorXd&, const MatrixXd&) {
    ControllerOutput o;
    o.input = VectorXd::Zero(1);
    return o;
  };
  EXPECT_NE(message(plain, s).find("the horizon is unknown"), std::string::npos);
  s.horizon = d.np + 1;
  EXPECT_NE(message(make_controller(lpv), s).find("but the controller's horizon is"),
            std::string::npos);
  s.horizon = d.np;
  s.output_matrix = 2 * MatrixXd::Identity(2, 2);
  EXPECT_NE(message(make_controller(lpv), s).find("differs from the controller's C"),
            std::string::npos);
  s.output_matrix = d.problem.system().output_matrix();  // the same C, given twice: fine
  EXPECT_EQ(message(make_controller(lpv), s), "no exception");
}

TEST(ClosedLoop, LpvMpcOnADoubleIntegratorMatchesTheLtiMpcLawAndTracks) {
  DoubleIntegrator d;
  LpvMpc lpv(d.problem);
  ZohPlant plant = d.plant();
  const VectorXd x0 = (VectorXd(2) << -0.5, 0.2).finished();
  ClosedLoopSettings s;
  s.steps = 60;
  s.horizon = d.np;
  s.k0 = 40;
  auto reference = [](Index, Eigen::Ref<VectorXd> r) { r << 1.0, 0.0; };
  const ClosedLoopResult res = run_closed_loop(plant, make_controller(lpv), reference, x0, s);
  ASSERT_EQ(res.log.steps(), 60);
  ASSERT_TRUE(res.log.completed);

  // Independent closed loop: the unconstrained LTI-MPC law from the batch form, applied to
  // the exact discretisation. LPV-MPC solves the same QP to ~1e-9 (lpv_test), and the loop is
  // stable, so per-step differences do not grow: 1e-7 leaves two orders of margin.
  const LinearBatch batch(d.a, d.b, d.np);
  MatrixXd qbar = MatrixXd::Zero(2 * d.np, 2 * d.np), rbar = MatrixXd::Zero(d.np, d.np);
  for (Index i = 0; i < d.np; ++i) {
    qbar.block(2 * i, 2 * i, 2, 2) = d.q;
    rbar(i, i) = d.r(0, 0);
  }
  const MatrixXd h = batch.gamma.transpose() * qbar * batch.gamma + rbar;
  VectorXd ref(2 * d.np);
  for (Index i = 0; i < d.np; ++i) ref.segment(2 * i, 2) << 1.0, 0.0;
  VectorXd x = x0;
  for (Index k = 0; k < 60; ++k) {
    EXPECT_LT((res.log.states.col(k) - x).cwiseAbs().maxCoeff(), 1e-7) << "k = " << k;
    const VectorXd u = h.llt().solve(batch.gamma.transpose() * qbar * (ref - batch.phi * x));
    EXPECT_NEAR(res.log.inputs(0, k), u[0], 1e-7) << "k = " << k;
    x = d.a * x + d.b * u.head(1);
    EXPECT_DOUBLE_EQ(res.log.time[k], 0.1 * double(k));
    EXPECT_EQ(res.log.references.col(k), (VectorXd(2) << 1.0, 0.0).finished());
  }
  // After 4 s the (stable, 2 × 2) closed loop has settled on the equilibrium r = (1, 0).
  EXPECT_LT(res.metrics.tracking_error_max, 1e-3);
  EXPECT_GT((res.log.references.col(0) - res.log.states.col(0)).cwiseAbs().maxCoeff(), 1.0);
  EXPECT_EQ(res.metrics.rejected_inputs, 0);
  EXPECT_EQ(res.metrics.controller_failures, 0);
  EXPECT_GE(res.metrics.iterations_mean, 1.0);
  EXPECT_GT(res.metrics.qp_time_mean_s, 0.0);
  EXPECT_GE(res.metrics.cycle_time_max_s, res.metrics.cycle_time_mean_s);
}

TEST(ClosedLoop, ReferenceWindowIsRkPlusOneToRkPlusNp) {
  ZohPlant plant = linear_plant(kA, kB, 0.1, 1);
  ClosedLoopSettings s;
  s.steps = 5;
  s.horizon = 3;
  auto reference = [](Index k, Eigen::Ref<VectorXd> r) { r << double(k), -double(k); };
  int calls = 0;
  Controller c = [&](Index k, const VectorXd&, const MatrixXd& w) {
    ++calls;
    EXPECT_EQ(w.rows(), 2);
    EXPECT_EQ(w.cols(), 3);
    for (Index i = 0; i < 3; ++i) {
      EXPECT_EQ(w(0, i), double(k + 1 + i));
      EXPECT_EQ(w(1, i), -double(k + 1 + i));
    }
    return ControllerOutput{VectorXd::Zero(1), 1, 0, 0, 1e-3, true, true, "fixed"};
  };
  const ClosedLoopResult res = run_closed_loop(plant, c, reference, VectorXd::Zero(2), s);
  EXPECT_EQ(calls, 5);
  for (Index k = 0; k < 5; ++k) EXPECT_EQ(res.log.references(0, k), double(k));
}

// The 99th percentile by nearest rank over 200 steps of 1, 2, …, 200 ms in shuffled order:
// the ⌈0.99·200⌉ = 198th smallest.
TEST(ClosedLoop, CycleTimePercentileIsTheNearestRank) {
  ClosedLoopLog log;
  const Index n = 200;
  log.sampling_period = 0.1;
  log.time = VectorXd::LinSpaced(n, 0.0, 0.1 * double(n - 1));
  log.states = MatrixXd::Zero(1, n);
  log.inputs = MatrixXd::Zero(1, n);
  log.references = MatrixXd::Zero(1, n);
  log.iterations.assign(std::size_t(n), 1);
  log.qp_time_s.assign(std::size_t(n), 0.0);
  log.simulation_time_s.assign(std::size_t(n), 0.0);
  for (Index k = 0; k < n; ++k) log.total_time_s.push_back(1e-3 * double((k * 37) % n + 1));
  log.ok.assign(std::size_t(n), true);
  log.rejected.assign(std::size_t(n), false);
  log.converged.assign(std::size_t(n), true);
  log.status.assign(std::size_t(n), "ok");
  const ClosedLoopMetrics m = compute_metrics(log, MatrixXd::Identity(1, 1), 0);
  EXPECT_DOUBLE_EQ(m.cycle_time_max_s, 0.2);
  EXPECT_DOUBLE_EQ(m.cycle_time_p99_s, 0.198);
}

TEST(ClosedLoop, MetricsOfAHandMadeTrajectory) {
  ClosedLoopLog log;
  log.sampling_period = 0.5;
  log.time = (VectorXd(4) << 0.0, 0.5, 1.0, 1.5).finished();
  log.states = (MatrixXd(2, 4) << 0.0, 0.5, 0.9, 1.2,  //
                5.0, 5.0, 5.0, 5.0)
                   .finished();
  log.inputs = MatrixXd::Zero(1, 4);
  log.references = (MatrixXd(1, 4) << 3.0, 1.0, 1.0, 1.0).finished();
  log.iterations = {1, 4, 2, 5};
  log.qp_time_s = {1e-3, 2e-3, 3e-3, 6e-3};
  log.simulation_time_s = {4e-3, 0.0, 0.0, 4e-3};
  log.total_time_s = {6e-3, 3e-3, 4e-3, 11e-3};
  log.ok = {true, false, true, true};
  log.rejected = {false, true, false, false};
  log.status = {"a", "b", "c", "d"};
  // Step 1 fell back (counted as a failure only), step 2 applied a regular input without
  // converging.
  log.converged = {true, false, false, true};
  const MatrixXd c = (MatrixXd(1, 2) << 1.0, 0.0).finished();  // velocity (5.0) not tracked
  const ClosedLoopMetrics m = compute_metrics(log, c, 1);
  // k ≥ 1: |1 − 0.5| = 0.5, |1 − 0.9| = 0.1, |1 − 1.2| = 0.2 (k = 0's 3.0 excluded).
  EXPECT_DOUBLE_EQ(m.tracking_error_max, 0.5);
  EXPECT_DOUBLE_EQ(m.cycle_time_mean_s, 6e-3);
  EXPECT_DOUBLE_EQ(m.cycle_time_max_s, 11e-3);
  EXPECT_DOUBLE_EQ(m.cycle_time_p99_s, 11e-3);  // ⌈0.99·4⌉ = 4th smallest of 4
  EXPECT_DOUBLE_EQ(m.iterations_mean, 3.0);
  // Sample std of {1, 4, 2, 5}: sqrt((4 + 1 + 1 + 4) / 3).
  EXPECT_DOUBLE_EQ(m.iterations_std, std::sqrt(10.0 / 3.0));
  EXPECT_DOUBLE_EQ(m.qp_time_mean_s, 3e-3);
  EXPECT_DOUBLE_EQ(m.simulation_time_mean_s, 2e-3);
  EXPECT_EQ(m.steps, 4);
  EXPECT_EQ(m.controller_failures, 1);
  EXPECT_EQ(m.rejected_inputs, 1);
  EXPECT_EQ(m.not_converged_steps, 1);
  EXPECT_DOUBLE_EQ(compute_metrics(log, c, 0).tracking_error_max, 3.0);
  EXPECT_TRUE(std::isnan(compute_metrics(log, c, 4).tracking_error_max));
  EXPECT_THROW(compute_metrics(log, MatrixXd::Identity(3, 3), 0), std::invalid_argument);
}

// Splits a CSV line at commas.
std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  return out;
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }

TEST(ClosedLoop, CsvRoundTripsBitForBit) {
  DoubleIntegrator d;
  LpvMpc lpv(d.problem);
  ZohPlant plant = d.plant();
  ClosedLoopSettings s;
  s.steps = 25;
  s.horizon = d.np;
  // An irrational-looking reference makes every digit of the numbers matter.
  auto reference = [](Index k, Eigen::Ref<VectorXd> r) {
    r << std::sin(0.37 * double(k)) / 3.0, std::cos(0.37 * double(k)) * 0.37 / 3.0;
  };
  const ClosedLoopResult res =
      run_closed_loop(plant, make_controller(lpv), reference, VectorXd::Constant(2, 0.1), s);
  const std::string path = ::testing::TempDir() + "sim_test_roundtrip.csv";
  write_csv(path, res.log);
  std::ifstream f(path);
  std::string line;
  ASSERT_TRUE(std::getline(f, line));
  EXPECT_EQ(line, "k,t,x1,x2,u1,r1,r2,iterations,qp_time_s,simulation_time_s,total_time_s");
  const ClosedLoopLog& log = res.log;
  Index k = 0;
  while (std::getline(f, line)) {
    const std::vector<std::string> c = split(line);
    ASSERT_EQ(c.size(), 11u) << line;
    auto num = [&](std::size_t i) { return std::strtod(c[i].c_str(), nullptr); };
    EXPECT_EQ(std::stol(c[0]), k);
    const double expected[] = {log.time[k],      log.states(0, k),     log.states(1, k),
                               log.inputs(0, k), log.references(0, k), log.references(1, k)};
    for (std::size_t i = 0; i < 6; ++i)
      EXPECT_TRUE(same_bits(num(i + 1), expected[i])) << "row " << k << " column " << i + 1;
    EXPECT_EQ(std::stoi(c[7]), log.iterations[std::size_t(k)]);
    EXPECT_TRUE(same_bits(num(8), log.qp_time_s[std::size_t(k)]));
    EXPECT_TRUE(same_bits(num(9), log.simulation_time_s[std::size_t(k)]));
    EXPECT_TRUE(same_bits(num(10), log.total_time_s[std::size_t(k)]));
    ++k;
  }
  EXPECT_EQ(k, 25);
  std::remove(path.c_str());
}

TEST(ClosedLoop, NonFiniteControllerOutputIsNeverApplied) {
  int plant_calls_with_nan = 0;
  ZohPlant plant(
      2, 1,
      [&](double, const VectorXd& x, const VectorXd& u, VectorXd& xdot) {
        if (!u.allFinite()) ++plant_calls_with_nan;
        xdot[0] = x[1];
        xdot[1] = u[0];
      },
      0.1, 2);
  ClosedLoopSettings s;
  s.steps = 8;
  s.horizon = 2;
  s.initial_input = VectorXd::Constant(1, 0.25);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Controller c = [&](Index k, const VectorXd&, const MatrixXd&) {
    ControllerOutput o;
    o.iterations = 1;
    o.status = "test";
    if (k == 0 || k == 3)
      o.input = VectorXd::Constant(1, nan);
    else if (k == 4)
      o.input = VectorXd::Constant(1, std::numeric_limits<double>::infinity());
    else if (k == 5)
      o.input = VectorXd::Zero(2);  // wrong size
    else if (k == 6)
      throw std::runtime_error("solver crashed");
    else
      o.input = VectorXd::Constant(1, double(k));
    return o;
  };
  auto reference = [](Index, Eigen::Ref<VectorXd> r) { r.setZero(); };
  const ClosedLoopResult res = run_closed_loop(plant, c, reference, VectorXd::Zero(2), s);
  EXPECT_EQ(plant_calls_with_nan, 0);
  ASSERT_EQ(res.log.steps(), 8);
  const double applied[] = {0.25, 1, 2, 2, 2, 2, 2, 7};  // held: initial, then the last good
  for (Index k = 0; k < 8; ++k) EXPECT_EQ(res.log.inputs(0, k), applied[k]) << "k = " << k;
  EXPECT_TRUE(res.log.inputs.allFinite());
  EXPECT_TRUE(res.log.states.allFinite());
  EXPECT_EQ(res.metrics.rejected_inputs, 5);
  EXPECT_EQ(res.metrics.controller_failures, 5);
  EXPECT_NE(res.log.status[6].find("solver crashed"), std::string::npos);
  EXPECT_TRUE(res.log.completed);
}

TEST(ClosedLoop, LpvEmOnVanDerPolWithGpTracksBetterThanZeroInput) {
  VanDerPolLoop v;
  LpvSettings settings;  // LPV-EM, εp = 1e-3, nloop = 10
  settings.acceleration_iterations = 5;
  LpvMpc lpv(v.setup.problem, settings);
  // Start on the reference: without control the oscillator drifts off towards its limit
  // cycle, so the comparison is about tracking rather than about a common transient.
  const VectorXd x0 = (VectorXd(2) << 0.0, 0.4).finished();
  ClosedLoopSettings s;
  s.steps = 30;
  s.horizon = v.setup.problem.horizon();
  s.k0 = 10;
  Index progress_calls = 0;
  s.progress = [&](Index done, double mean) {
    ++progress_calls;
    EXPECT_GT(done, 0);
    EXPECT_GT(mean, 0.0);
  };
  const ClosedLoopResult lpv_run =
      run_closed_loop(v.plant, make_controller(lpv), VanDerPolLoop::reference, x0, s);
  EXPECT_EQ(progress_calls, 3);  // after 10, 20, 30 steps
  Controller zero = [](Index, const VectorXd&, const MatrixXd&) {
    return ControllerOutput{VectorXd::Zero(1), 0, 0, 0, 0, true, true, "zero"};
  };
  s.progress = nullptr;
  const ClosedLoopResult zero_run = run_closed_loop(v.plant, zero, VanDerPolLoop::reference, x0, s);
  ASSERT_TRUE(lpv_run.log.completed);
  EXPECT_EQ(lpv_run.metrics.rejected_inputs, 0);
  EXPECT_LE(lpv_run.log.inputs.cwiseAbs().maxCoeff(), 3.0);  // the input box
  EXPECT_GE(lpv_run.metrics.iterations_mean, 1.0);
  EXPECT_GT(lpv_run.metrics.simulation_time_mean_s, 0.0);
  std::printf("VdP 30 steps: LPV-EM error %.4f (iterations %.2f ± %.2f), zero input %.4f\n",
              lpv_run.metrics.tracking_error_max, lpv_run.metrics.iterations_mean,
              lpv_run.metrics.iterations_std, zero_run.metrics.tracking_error_max);
  EXPECT_LT(lpv_run.metrics.tracking_error_max, zero_run.metrics.tracking_error_max);
}

}  // namespace
}  // namespace gpmpc
