// The pendulum example: the learned friction, `gpmpc fit` on the example's training data giving
// the example's model, and a shortened closed loop in which LPV-EM tracks like NL-EM.
#include "pendulum/pendulum.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/closed_loop_expectations.hpp"
#include "gpmpc/gp/model_file.hpp"

namespace gpmpc::examples::pendulum {
namespace {

namespace fs = std::filesystem;

std::string read_file(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

struct Fitted {
  fs::path dir = fs::temp_directory_path() / "gpmpc_pendulum_test";
  Settings settings;
  GpModel model;
  Fitted() {
    fs::create_directories(dir);
    write_excitation_log(settings, (dir / "log.csv").string());
    model =
        fit_friction_model(settings, (dir / "log.csv").string(), (dir / "training.csv").string());
  }
};

const Fitted& fitted() {
  static const Fitted f;
  return f;
}

TEST(PendulumExample, TheGpLearnsTheFrictionFromTheLog) {
  const GpModel& model = fitted().model;
  ASSERT_EQ(model.output_dim(), 1);
  EXPECT_LE(model.output(0).size(), fitted().settings.max_dictionary);
  // g = −τf/(m l²) up to the midpoint rule's O(Ts²) error and the averaging of τf over one
  // period (|Δω| ≤ Ts·|θ̈| ≈ 0.5 rad/s, where tanh(ω/0.1) bends): away from the bend the mean
  // is within 0.1 N·m of the truth, well inside the friction's range of ±1.5 N·m.
  VectorXd w(1);
  for (double v = -2.0; v <= 2.0; v += 0.1) {
    if (std::abs(v) < 0.4) continue;
    w[0] = v;
    EXPECT_NEAR(model.output(0).mean(w), -friction_torque(v), 0.1) << "omega = " << v;
  }
}

TEST(PendulumExample, GpmpcFitOnTheTrainingDataGivesTheSameModel) {
  const fs::path dir = fitted().dir;
  save_model(fitted().model, (dir / "example.gp.json").string());
  const std::string command = std::string(GPMPC_CLI_PATH) + " fit --data " +
                              (dir / "training.csv").string() +
                              " --inputs omega --outputs z --max-dictionary " +
                              std::to_string(fitted().settings.max_dictionary) + " -o " +
                              (dir / "cli.gp.json").string() + " > /dev/null 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  EXPECT_EQ(read_file(dir / "cli.gp.json"), read_file(dir / "example.gp.json"));
}

TEST(PendulumExample, ShortLoopLpvEmTracksLikeNlEmWithinTheSpeedLimit) {
  Settings settings = fitted().settings;
  settings.steps = 60;  // 3 s: the first half period of the reference and its turn
  const auto model = std::make_shared<const GpModel>(fitted().model);
  const GpSystem system = make_system(model, settings);
  const MpcProblem problem = make_problem(system, settings);
  const ControllerRun lpv = run_controller("LPV-EM", problem, settings);
  const ControllerRun nl = run_controller("NL-EM", problem, settings);
  for (const ControllerRun* run : {&lpv, &nl}) {
    const ClosedLoopMetrics& m = run->result.metrics;
    EXPECT_EQ(m.controller_failures, 0) << run->name;
    EXPECT_EQ(m.steps, 60) << run->name;
    EXPECT_LE(run->result.log.states.row(1).cwiseAbs().maxCoeff(), 2.5) << run->name;
    EXPECT_LE(run->result.log.inputs.cwiseAbs().maxCoeff(), 8.0) << run->name;
  }
  const double e_lpv = lpv.result.metrics.tracking_error_max;
  const double e_nl = nl.result.metrics.tracking_error_max;
  EXPECT_LT(e_nl, 0.2);  // from rest at θ = 0 onto a reference that starts at 0
  EXPECT_LE(e_lpv, 1.1 * e_nl);
}

// A 10 s horizon (Np = 200): the first linearisation at rest predicts a plan whose simulation
// swings the pendulum over, which the unglobalised iteration cannot leave (every step at
// nloop, the loop spinning or its QPs infeasible under the tightened speed limit). With the
// line search LPV-EM converges on at least 99 % of the steps and tracks within 10 % of NL-EM
// on the same problem. NL-EM at Np = 200 takes seconds per step, so the CI-sized test compares
// with NL-EM at the tutorial's Np = 25 (which tracks like NL-EM at Np = 200); the heavy test
// runs both at Np = 200.
void expect_long_horizon_lpv_em_converges_and_tracks_like_nl_em(Index steps, Index nl_horizon) {
  Settings settings = fitted().settings;
  settings.horizon = 200;
  settings.steps = steps;
  const auto model = std::make_shared<const GpModel>(fitted().model);
  const GpSystem system = make_system(model, settings);
  const MpcProblem problem = make_problem(system, settings);
  const ControllerRun lpv = run_controller("LPV-EM", problem, settings);
  Settings nl_settings = settings;
  nl_settings.horizon = nl_horizon;
  const MpcProblem nl_problem = make_problem(system, nl_settings);
  const ControllerRun nl = run_controller("NL-EM", nl_problem, nl_settings);
  expect_converges_and_tracks_like(lpv.result.metrics, nl.result.metrics, steps);
}

// CI-sized: the first 5 s (one period of the reference), NL-EM at Np = 25.
TEST(PendulumExample, LongHorizonLpvEmConvergesAndTracksLikeNlEm) {
  expect_long_horizon_lpv_em_converges_and_tracks_like_nl_em(100, 25);
}

// The example's full 400 steps (heavy: run by the ctest test pendulum_long_horizon_full_run).
TEST(PendulumExample, DISABLED_LongHorizonFullLoopLpvEmConvergesAndTracksLikeNlEm) {
  expect_long_horizon_lpv_em_converges_and_tracks_like_nl_em(400, 200);
}

}  // namespace
}  // namespace gpmpc::examples::pendulum
