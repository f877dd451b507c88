// The online-learning example: the period errors, a shortened run in which the GP that starts
// from 3 samples learns to track like the offline-trained one, and faulty transitions fed to
// the learner inside the loop, which it rejects without losing anything it learned.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <limits>

#include "online/online.hpp"

namespace gpmpc::examples::online {
namespace {

TEST(OnlineExample, PeriodErrorsAreTheMaximaOverTheFirstAndTheLastPeriod) {
  ClosedLoopLog log;
  const Index n = 12, period = 4;
  log.states = MatrixXd::Zero(2, n);
  log.references = MatrixXd::Zero(2, n);
  log.time = VectorXd::LinSpaced(n, 0, double(n - 1));
  log.references(0, 1) = 0.5;    // first period
  log.states(1, 3) = -0.25;      // first period, C selects it too
  log.references(1, 5) = 9.0;    // middle period: in neither
  log.references(0, 8) = -0.75;  // last period
  log.states(0, 11) = 0.125;
  const PeriodErrors e = period_errors(log, MatrixXd(), period);
  EXPECT_EQ(e.first, 0.5);
  EXPECT_EQ(e.last, 0.75);
  EXPECT_DOUBLE_EQ(e.first_rms, std::sqrt((0.25 + 0.0625) / 4));
  EXPECT_DOUBLE_EQ(e.last_rms, std::sqrt((0.5625 + 0.015625) / 4));
  // With C = (0 1) only the velocity is tracked (a reference of one row).
  ClosedLoopLog velocity = log;
  velocity.references = MatrixXd::Zero(1, n);
  velocity.references(0, 9) = 0.0625;
  const MatrixXd c = (MatrixXd(1, 2) << 0, 1).finished();
  const PeriodErrors v = period_errors(velocity, c, period);
  EXPECT_EQ(v.first, 0.25);
  EXPECT_EQ(v.last, 0.0625);
  EXPECT_THROW(period_errors(log, c, period), std::invalid_argument);  // 2 reference rows
  EXPECT_THROW(period_errors(log, MatrixXd(), 0), std::invalid_argument);
  EXPECT_THROW(period_errors(log, MatrixXd(), n + 1), std::invalid_argument);
}

TEST(OnlineExample, FrictionErrorIsTheLargestOnTheGrid) {
  // A GP with no points is its prior: mean 0, so the error is max |gd| over the range; gd is
  // odd and increasing in |v| beyond the Stribeck dip (the grid includes v = 3 exactly).
  const GpOutput prior(SeArdHyperparameters{1.0, VectorXd::Constant(1, 0.5), 0.1},
                       RowMatrixX<double>(0, 1), VectorXd(0));
  EXPECT_EQ(friction_error_max(prior, 2.0, 3.0), std::abs(vanderpol::friction(3.0)));
  EXPECT_EQ(friction_error_max(prior, -1.0, -1.0), std::abs(vanderpol::friction(-1.0)));
  EXPECT_THROW(friction_error_max(prior, 1.0, 0.0), std::invalid_argument);
}

TEST(OnlineExample, PeriodsAndSnapshots) {
  Settings settings;
  EXPECT_EQ(steps_per_period(settings), 350);
  EXPECT_EQ(total_steps(settings), 4 * 350);
  EXPECT_EQ(snapshot_steps(settings), (std::vector<Index>{0, 349, 699, 1399}));
  settings.periods = 1;
  EXPECT_EQ(snapshot_steps(settings), (std::vector<Index>{0, 349}));
  settings.vanderpol.sampling_period = 0.03;  // 7 s is not a whole number of these
  EXPECT_THROW(steps_per_period(settings), std::invalid_argument);
}

// Two periods of the reference, both rows. The online GP must learn within the run: the
// second period's error clearly below the first's, and close to the offline GP's.
TEST(OnlineExample, TwoPeriodsTheOnlineGpLearnsToTrackLikeTheOfflineOne) {
  Settings settings;
  settings.periods = 2;
  const ControllerRun offline = run_offline(settings);
  const OnlineRun online = run_online(settings);
  const Index steps = total_steps(settings);

  for (const ControllerRun* run : {&offline, &online.run}) {
    SCOPED_TRACE(run->name);
    const ClosedLoopMetrics& m = run->result.metrics;
    EXPECT_TRUE(run->result.log.completed);
    EXPECT_EQ(m.steps, steps);
    EXPECT_EQ(m.controller_failures, 0);
  }
  const auto& on = online.run.extra;
  const auto& off = offline.extra;
  const double first = on.at("tracking_error_max_first_period");
  const double last = on.at("tracking_error_max_last_period");
  const double offline_last = off.at("tracking_error_max_last_period");
  std::cout << "first / last period max error: online " << first << " / " << last << ", offline "
            << off.at("tracking_error_max_first_period") << " / " << offline_last << "; dictionary "
            << on.at("dictionary_size_start") << " -> " << on.at("dictionary_size_final") << "\n";
  // The start GP (3 samples near rest) tracks worse than the offline one; after one period of
  // learning the online GP tracks within 10 % of it (measured: 0.047 → 0.012 against 0.036).
  EXPECT_GT(first, off.at("tracking_error_max_first_period"));
  EXPECT_LT(last, 0.5 * first) << "the online GP did not learn within the run";
  EXPECT_LT(last, 1.1 * offline_last);

  // The dictionary starts at ≤ 3 points, grows within its budget, and every sample of the
  // loop is accounted for (one per step after the first).
  EXPECT_LE(online.start.velocity.size(), 3);
  EXPECT_EQ(online.snapshots.front().gp.size(), online.start.velocity.size());
  EXPECT_GT(on.at("dictionary_size_final"), 2 * on.at("dictionary_size_start"));
  EXPECT_LE(on.at("dictionary_size_final"), double(settings.budget.budget));
  const SampleCounters& c = online.counters.back();
  EXPECT_EQ(c.offered, steps - 1);
  EXPECT_EQ(c.offered, c.admitted + c.not_informative + c.not_finite + c.outliers + c.refused);
  EXPECT_EQ(c.not_finite, 0);  // the plant's measurements are finite
  EXPECT_EQ(Index(on.at("dictionary_size_final")),
            online.start.velocity.size() + c.admitted - c.evicted);

  // The time per input includes the update.
  for (Index k = 1; k < steps; ++k)
    ASSERT_GE(online.run.result.log.total_time_s[std::size_t(k)],
              online.update_time_s[std::size_t(k)])
        << k;
  EXPECT_GT(on.at("update_time_mean_s"), 0.0);
}

// Faulty transitions offered to the learner inside the loop (beside the true one of their
// step): NaN and Inf measurements and velocity glitches far outside the model's predictive
// band. Each is rejected and counted, and the loop is bitwise the loop without them: the
// final posterior and the whole trajectory.
TEST(OnlineExample, FaultyTransitionsAreRejectedAndNothingLearnedIsLost) {
  Settings settings;
  settings.periods = 1;
  const OnlineRun clean = run_online(settings);

  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const double ts = settings.vanderpol.sampling_period;
  Index injected_not_finite = 0, injected_outliers = 0;
  std::vector<std::string> wrong;  // faulty offers that were not rejected as they should be
  // From step 2 on (the learner has seen a transition) and until late in the period, so that
  // faults meet both the start GP and a grown one.
  const LearnerHook inject = [&](Index k, TransitionLearner& learner) {
    if (k < 2 || k % 7 != 0) return;
    const Eigen::Vector2d x = vanderpol::reference_at(ts * double(k - 1));
    const VectorXd u = VectorXd::Constant(1, 0.3);
    // The Euler step (48) plus Bd·gd(x2): a next state whose residual is the true friction.
    VectorXd xn(2);
    xn[0] = x[0] + ts * x[1];
    xn[1] = x[1] + ts * ((1 - x[0] * x[0]) * x[1] - x[0] + u[0] + vanderpol::friction(x[1]));
    auto offer = [&](const VectorXd& a, const VectorXd& b, const VectorXd& c,
                     SampleStatus expected) {
      const SampleStatus s = learner.learn(a, b, c)[0];
      (expected == SampleStatus::not_finite ? injected_not_finite : injected_outliers) += 1;
      if (s != expected)
        wrong.push_back("step " + std::to_string(k) + ": " + to_string(s) + " instead of " +
                        to_string(expected));
    };
    VectorXd bad = x;
    switch ((k / 7) % 5) {
      case 0:
        bad[1] = nan;  // the measured velocity
        offer(bad, u, xn, SampleStatus::not_finite);
        break;
      case 1:
        offer(x, VectorXd::Constant(1, inf), xn, SampleStatus::not_finite);  // the input
        break;
      case 2: {
        VectorXd next = xn;
        next[0] = -inf;  // the next position
        offer(x, u, next, SampleStatus::not_finite);
        break;
      }
      case 3: {
        VectorXd next = xn;
        next[1] += 5.0;  // a velocity glitch: z jumps by 5/Ts = 250 over f's residual
        offer(x, u, next, SampleStatus::outlier);
        break;
      }
      case 4: {
        VectorXd next = xn;
        next[1] -= 2.0;  // z jumps by −100
        offer(x, u, next, SampleStatus::outlier);
        break;
      }
    }
  };
  const OnlineRun faulty = run_online(settings, {}, inject);

  EXPECT_TRUE(wrong.empty()) << wrong.size() << " faulty samples not rejected, first: "
                             << (wrong.empty() ? "" : wrong.front());
  ASSERT_GT(injected_not_finite, 10);
  ASSERT_GT(injected_outliers, 10);
  const SampleCounters &a = clean.counters.back(), &b = faulty.counters.back();
  EXPECT_EQ(b.offered - a.offered, injected_not_finite + injected_outliers);
  EXPECT_EQ(b.not_finite - a.not_finite, injected_not_finite);
  EXPECT_EQ(b.outliers - a.outliers, injected_outliers);
  EXPECT_EQ(b.admitted, a.admitted);
  EXPECT_EQ(b.evicted, a.evicted);
  EXPECT_EQ(b.not_informative, a.not_informative);
  EXPECT_EQ(faulty.run.extra.at("samples_rejected") - clean.run.extra.at("samples_rejected"),
            double(injected_not_finite + injected_outliers));
  EXPECT_GT(a.admitted, 0);  // the clean loop did learn something that could be lost

  // Bitwise: a rejected sample leaves the output unchanged and is not copied into the model.
  const GpOutput &p = clean.final_model.output(0), &q = faulty.final_model.output(0);
  ASSERT_EQ(p.size(), q.size());
  EXPECT_TRUE(p.inputs() == q.inputs());
  EXPECT_TRUE(p.targets() == q.targets());
  EXPECT_TRUE(p.beta() == q.beta());
  EXPECT_TRUE(p.cholesky_lower() == q.cholesky_lower());
  EXPECT_TRUE(p.gram_inverse() == q.gram_inverse());
  EXPECT_EQ(clean.final_model.revision(), faulty.final_model.revision());
  EXPECT_TRUE(clean.run.result.log.states == faulty.run.result.log.states);
  EXPECT_TRUE(clean.run.result.log.inputs == faulty.run.result.log.inputs);
  EXPECT_EQ(clean.dictionary_size, faulty.dictionary_size);
}

}  // namespace
}  // namespace gpmpc::examples::online
