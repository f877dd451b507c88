// Online dictionary updates (gpmpc/gp/online.hpp) against a batch GP refitted on the same
// points with the same hyperparameters: posterior, factorisation and all three moment methods;
// refused updates; no allocation in add() and remove().
#include "support/eigen_no_malloc.hpp"  // first: before any Eigen header
// clang-format off
#include <gtest/gtest.h>
// clang-format on

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "gpmpc/gp/online.hpp"
#include "gpmpc/moments/evaluator.hpp"
#include "support/allocation_counter.hpp"
#include "support/random_models.hpp"

namespace gpmpc {
namespace {

constexpr double relative_tol = 1e-10;

// |a − b| ≤ 1e-10 · max(‖b‖max, scale), entrywise: normwise relative, with `scale` (the
// quantity's natural size, e.g. the prior variance) as the floor for entries that vanish.
template <typename A, typename B>
::testing::AssertionResult relatively_near(const Eigen::MatrixBase<A>& a,
                                           const Eigen::MatrixBase<B>& b, double scale) {
  const double size = std::max(b.cwiseAbs().maxCoeff(), scale);
  const std::string mismatch = test::eigen_mismatch(a, b, relative_tol * size);
  if (mismatch.empty()) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << mismatch;
}
::testing::AssertionResult relatively_near(double a, double b, double scale) {
  if (std::abs(a - b) <= relative_tol * std::max(std::abs(b), scale))
    return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << a << " vs " << b << " (scale " << scale << ")";
}

// The GP refitted from scratch (one Cholesky factorisation) on the online output's points.
GpOutput batch_refit(const OnlineGpOutput& o) {
  return GpOutput(o.hyperparameters(), RowMatrixX<double>(o.inputs()), VectorXd(o.targets()),
                  o.scaling());
}

// A smooth measured function of w (the residual a controller would learn), with noise.
double measurement(const VectorXd& w, std::mt19937_64& rng) {
  std::normal_distribution<double> noise(0.0, 0.05);
  return std::sin(1.3 * w[0]) + 0.5 * std::cos(w[w.size() - 1]) + noise(rng);
}

// One output of `online` against its batch refit: L, β, K⁻¹ and the posterior.
void expect_output_matches_batch(const OnlineGpOutput& online, std::mt19937_64& rng) {
  const GpOutput batch = batch_refit(online);
  const double prior_var = online.hyperparameters().signal_variance();
  const double s = online.scaling().output_scale;
  ASSERT_TRUE(relatively_near(online.cholesky_lower(), batch.cholesky_lower(), 0));
  ASSERT_TRUE(relatively_near(online.beta(), batch.beta(), 0));
  ASSERT_TRUE(relatively_near(online.gram_inverse(), batch.gram_inverse(), 0));
  VectorXd work(online.capacity());
  for (int k = 0; k < 10; ++k) {
    const VectorXd x = test::random_vector(rng, online.input_dim(), 2.0);
    ASSERT_TRUE(relatively_near(online.mean(x), batch.mean(x), s * std::sqrt(prior_var)));
    for (Noise noise : {Noise::exclude, Noise::include})
      ASSERT_TRUE(relatively_near(online.variance(x, noise, work), batch.variance(x, noise),
                                  s * s * prior_var));
  }
}

// The moments of the online model (handed over without refactorising) against those of the
// batch refit, for every method, at random uncertain inputs.
void expect_moments_match_batch(const OnlineGpModel& online, std::mt19937_64& rng) {
  const GpModel online_model = online.to_gp_model();
  std::vector<GpOutput> outs;
  for (Index i = 0; i < online.output_dim(); ++i) outs.push_back(batch_refit(online.output(i)));
  const GpModel batch_model(std::move(outs));
  MomentEvaluator online_eval(online_model), batch_eval(batch_model);
  Moments a = online_eval.make_result(), b = batch_eval.make_result();
  double scale = 0;  // the largest prior variance of z
  for (Index i = 0; i < online.output_dim(); ++i) {
    const double s = online.output(i).scaling().output_scale;
    scale = std::max(scale, s * s * online.output(i).hyperparameters().signal_variance());
  }
  const Index dim = online.input_dim();
  for (int k = 0; k < 3; ++k) {
    const VectorXd mu = test::random_vector(rng, dim, 1.5);
    const MatrixXd cov = test::random_covariance(rng, dim, dim - k % 2, 0.3);
    for (MomentMethod method :
         {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
      ASSERT_EQ(online_eval.evaluate(method, mu, cov, a), MomentStatus::success);
      ASSERT_EQ(batch_eval.evaluate(method, mu, cov, b), MomentStatus::success);
      ASSERT_TRUE(relatively_near(a.mean, b.mean, std::sqrt(scale)));
      ASSERT_TRUE(relatively_near(a.cov, b.cov, scale));
      ASSERT_TRUE(relatively_near(a.cross_cov, b.cross_cov, std::sqrt(scale)));
      ASSERT_TRUE(relatively_near(a.cross_gain, b.cross_gain, std::sqrt(scale)));
    }
  }
}

// Two outputs (one scaled, z = m + s·g) with a few starting points each.
GpModel starting_model(std::mt19937_64& rng, Index dim) {
  GpOutput first = test::random_gp_output(rng, dim, 3);
  GpOutput second = test::random_gp_output(rng, dim, 1);
  GpOutput scaled(second.hyperparameters(), second.inputs(), second.targets(),
                  OutputScaling{0.4, 2.5});
  return GpModel({first, scaled});
}

class RandomUpdates : public ::testing::TestWithParam<Index> {};

// 1000 random additions and removals per output (each dictionary grows from its 1 or 3
// starting points to about 80 % of the capacity and wanders there, reaching it now and then);
// after every 100 steps everything equals the batch refit to 1e-10.
TEST_P(RandomUpdates, ThousandAddsAndRemovesMatchBatchRefit) {
  const Index dim = GetParam();
  std::mt19937_64 rng(17 + static_cast<std::uint64_t>(dim));
  OnlineSettings settings;
  settings.capacity = 40;
  OnlineGpModel online(starting_model(rng, dim), settings);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  int adds = 0, removes = 0;
  Index largest = 0;
  for (int step = 1; step <= 1000; ++step) {
    for (Index i = 0; i < online.output_dim(); ++i) {
      OnlineGpOutput& o = online.output(i);
      // Grow towards 80 % of the capacity, then hover there (now and then full).
      const double p_add = 5 * o.size() < 4 * o.capacity() ? 0.75 : 0.35;
      if (o.size() == 0 || (o.size() < o.capacity() && u01(rng) < p_add)) {
        const VectorXd w = test::random_vector(rng, dim, 1.5);
        ASSERT_EQ(o.add(w, measurement(w, rng)), OnlineStatus::success) << "step " << step;
        ++adds;
      } else {
        const auto index = static_cast<Index>(u01(rng) * static_cast<double>(o.size()));
        ASSERT_EQ(o.remove(std::min(index, o.size() - 1)), OnlineStatus::success);
        ++removes;
      }
      largest = std::max(largest, o.size());
    }
    if (step % 100 == 0) {
      for (Index i = 0; i < online.output_dim(); ++i)
        expect_output_matches_batch(online.output(i), rng);
      expect_moments_match_batch(online, rng);
    }
  }
  EXPECT_EQ(adds + removes, 1000 * online.output_dim());
  EXPECT_GT(removes, 400 * online.output_dim());
  EXPECT_EQ(largest, settings.capacity);
}

// D = 2 takes the flat small-D reduction of the exact moments, D = 6 the GEMM panels.
INSTANTIATE_TEST_SUITE_P(InputDims, RandomUpdates, ::testing::Values(Index(2), Index(6)));

// Everything add() and remove() may change.
struct OutputState {
  RowMatrixX<double> inputs;
  MatrixXd chol, gram_inverse;
  VectorXd targets, beta;
  bool operator==(const OutputState& o) const {
    return same(inputs, o.inputs) && same(chol, o.chol) && same(gram_inverse, o.gram_inverse) &&
           same(targets, o.targets) && same(beta, o.beta);
  }
  // Equal sizes and bitwise equal entries (Eigen's == needs equal sizes).
  template <typename M>
  static bool same(const M& a, const M& b) {
    return a.rows() == b.rows() && a.cols() == b.cols() &&
           std::equal(a.data(), a.data() + a.size(), b.data());
  }
};
OutputState state_of(const OnlineGpOutput& o) {
  return {o.inputs(), o.cholesky_lower(), o.gram_inverse(), o.targets(), o.beta()};
}

TEST(OnlineGpOutput, RefusedUpdatesLeaveTheOutputBitwiseUnchanged) {
  // Without noise a repeated point makes K singular: add() must refuse it.
  SeArdHyperparameters hyper{1.0, VectorXd::Constant(2, 0.7), 0.0};
  RowMatrixX<double> x(3, 2);
  x << 0, 0, 1, 0, 0, 1;
  OnlineSettings settings;
  settings.capacity = 4;
  OnlineGpOutput o(GpOutput(hyper, x, VectorXd::Constant(3, 0.5)), settings);
  const OutputState before = state_of(o);

  EXPECT_EQ(o.add(Eigen::Vector2d(1, 0), 0.3), OnlineStatus::not_positive_definite);
  EXPECT_EQ(o.add(Eigen::Vector2d(1, 1e-9), 0.3), OnlineStatus::not_positive_definite);
  EXPECT_EQ(o.add(Eigen::Vector2d(NAN, 0), 0.3), OnlineStatus::sample_not_finite);
  EXPECT_EQ(o.add(Eigen::Vector2d(2, 2), INFINITY), OnlineStatus::sample_not_finite);
  EXPECT_EQ(o.remove(-1), OnlineStatus::index_out_of_range);
  EXPECT_EQ(o.remove(3), OnlineStatus::index_out_of_range);
  EXPECT_EQ(o.size(), 3);
  EXPECT_TRUE(state_of(o) == before);

  ASSERT_EQ(o.add(Eigen::Vector2d(2, 2), 0.1), OnlineStatus::success);
  const OutputState full = state_of(o);
  EXPECT_EQ(o.add(Eigen::Vector2d(-2, 2), 0.1), OnlineStatus::dictionary_full);
  EXPECT_TRUE(state_of(o) == full);
  EXPECT_FALSE(full == before);  // the comparison can fail
}

TEST(OnlineGpOutput, EmptiedOutputIsThePrior) {
  std::mt19937_64 rng(5);
  const GpOutput start = test::random_gp_output(rng, 2, 4);
  OnlineSettings settings;
  settings.capacity = 4;
  OnlineGpOutput o(start, settings);
  for (int k = 0; k < 4; ++k) ASSERT_EQ(o.remove(0), OnlineStatus::success);
  VectorXd work(4);
  const Eigen::Vector2d w(0.3, -0.2);
  EXPECT_EQ(o.mean(w), 0.0);
  EXPECT_EQ(o.variance(w, Noise::exclude, work), start.hyperparameters().signal_variance());
  EXPECT_EQ(o.to_gp_output().size(), 0);
}

TEST(OnlineGpOutput, CapacitySmallerThanTheStartingDictionaryThrows) {
  std::mt19937_64 rng(6);
  OnlineSettings settings;
  settings.capacity = 3;
  EXPECT_THROW(OnlineGpOutput(test::random_gp_output(rng, 2, 4), settings), std::invalid_argument);
  settings.capacity = 0;
  EXPECT_THROW(OnlineGpOutput(test::random_gp_output(rng, 2, 0), settings), std::invalid_argument);
}

TEST(OnlineGpModel, SetupErrorNamesTheOutput) {
  std::mt19937_64 rng(8);
  const GpModel model({test::random_gp_output(rng, 2, 2), test::random_gp_output(rng, 2, 5)});
  OnlineSettings settings;
  settings.capacity = 4;
  try {
    OnlineGpModel online(model, settings);
    ADD_FAILURE() << "a capacity below output 1's dictionary was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("output 1"), std::string::npos) << e.what();
  }
  settings.capacity = 5;
  const OnlineGpModel online(model, settings);
  EXPECT_EQ(online.output_dim(), 2);
  EXPECT_EQ(online.output(1).size(), 5);
}

TEST(OnlineGpOutput, AddRemoveAndEvaluationDoNotAllocate) {
  std::mt19937_64 rng(7);
  OnlineSettings settings;
  settings.capacity = 50;
  OnlineGpOutput o(test::random_gp_output(rng, 3, 10), settings);
  const int steps = 400;
  RowMatrixX<double> samples(steps, 3);
  VectorXd values(steps), draws(steps), work(settings.capacity);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (int k = 0; k < steps; ++k) {
    const VectorXd w = test::random_vector(rng, 3, 1.5);
    samples.row(k) = w.transpose();
    values[k] = measurement(w, rng);
    draws[k] = u01(rng);
  }
  int changes = 0;
  double sink = 0;
  Eigen::internal::set_is_malloc_allowed(false);
  const long n = test::allocations_during([&] {
    for (int k = 0; k < steps; ++k) {
      const bool add = o.size() < 20 || (o.size() < o.capacity() && draws[k] < 0.5);
      const OnlineStatus s =
          add ? o.add(samples.row(k).transpose(), values[k])
              : o.remove(static_cast<Index>(draws[k] * static_cast<double>(o.size())));
      changes += s == OnlineStatus::success;
      sink += o.mean(samples.row(k).transpose()) +
              o.variance(samples.row(k).transpose(), Noise::include, work);
    }
  });
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_EQ(n, 0);
  EXPECT_EQ(changes, steps);
  EXPECT_TRUE(std::isfinite(sink));
  // The counter sees an allocation when there is one (Eigen's malloc is not counted under
  // AddressSanitizer, which owns malloc).
  EXPECT_GE(test::allocations_during([] {
              VectorXd v(64);
              v.setOnes();
            }),
            test::allocation_counter_sees_malloc() ? 1 : 0);
}

// ---------------------------------------------------------------------------------------------
// The budgeted policy.

double counted(const SampleCounters& c) {
  return static_cast<double>(c.admitted + c.not_informative + c.not_finite + c.outliers +
                             c.refused);
}

// A GP with a small noise, so that a dictionary point's latent variance is far below 1 % of
// the prior and a large error there is an outlier.
GpOutput quiet_output(std::mt19937_64& rng, Index n) {
  SeArdHyperparameters hyper{1.0, VectorXd::Constant(2, 0.6), 0.02};
  RowMatrixX<double> x(n, 2);
  VectorXd y(n);
  for (Index t = 0; t < n; ++t) {
    x.row(t) = test::random_vector(rng, 2, 2.0).transpose();
    y[t] = measurement(x.row(t).transpose(), rng);
  }
  return GpOutput(hyper, x, y);
}

TEST(BudgetedGpOutput, RejectsNonFiniteOutlierAndUninformativeSamplesAndCountsThem) {
  std::mt19937_64 rng(11);
  BudgetSettings settings;
  settings.budget = 20;
  BudgetedGpOutput gp(quiet_output(rng, 10), settings);
  const OutputState before = state_of(gp.output());
  const VectorXd x0 = gp.output().inputs().row(0).transpose();
  VectorXd work(21);
  const double sigma_y = std::sqrt(gp.output().variance(x0, Noise::include, work));
  const double mu = gp.output().mean(x0);

  EXPECT_EQ(gp.offer(Eigen::Vector2d(NAN, 0), 0.0), SampleStatus::not_finite);
  EXPECT_EQ(gp.offer(Eigen::Vector2d(0, INFINITY), 0.0), SampleStatus::not_finite);
  EXPECT_EQ(gp.offer(x0, NAN), SampleStatus::not_finite);
  EXPECT_EQ(gp.offer(x0, mu + 7 * sigma_y), SampleStatus::outlier);
  EXPECT_EQ(gp.offer(x0, mu - 50 * sigma_y), SampleStatus::outlier);
  EXPECT_EQ(gp.offer(x0, mu + 0.5 * sigma_y), SampleStatus::not_informative);
  EXPECT_TRUE(state_of(gp.output()) == before);
  const SampleCounters& c = gp.counters();
  EXPECT_EQ(c.offered, 6);
  EXPECT_EQ(c.not_finite, 3);
  EXPECT_EQ(c.outliers, 2);
  EXPECT_EQ(c.not_informative, 1);
  EXPECT_EQ(c.admitted, 0);

  // Within the error threshold but off the dictionary: informative by its variance.
  EXPECT_EQ(gp.offer(Eigen::Vector2d(5, 5), 0.0), SampleStatus::admitted);
  // At a dictionary point, 3 σ off: informative by its error.
  EXPECT_EQ(gp.offer(x0, mu + 3 * sigma_y), SampleStatus::admitted);
  EXPECT_EQ(gp.output().size(), 12);
  EXPECT_EQ(c.admitted, 2);
  EXPECT_EQ(c.evicted, 0);
}

// Leave-one-out predictive variance of point τ, by refitting without it (independent of the
// identity 1/[K⁻¹]ττ the policy uses).
double leave_one_out_variance(const OnlineGpOutput& o, Index tau) {
  RowMatrixX<double> x(o.size() - 1, o.input_dim());
  VectorXd z(o.size() - 1);
  for (Index t = 0, k = 0; t < o.size(); ++t) {
    if (t == tau) continue;
    x.row(k) = o.inputs().row(t);
    z[k++] = o.targets()[t];
  }
  const GpOutput without(o.hyperparameters(), x, z, o.scaling());
  return without.variance(VectorXd(o.inputs().row(tau).transpose()), Noise::include);
}

// 300 samples spread over the plane with a budget of 8: the dictionary never exceeds it, each
// eviction removes the older point of smallest leave-one-out variance (computed by refits with
// the new sample in), and the result is still the batch posterior of the points kept.
TEST(BudgetedGpOutput, KeepsTheBudgetAndEvictsTheBestPredictedPoint) {
  std::mt19937_64 rng(12);
  BudgetSettings settings;
  settings.budget = 8;
  BudgetedGpOutput gp(quiet_output(rng, 0), settings);
  int evictions_checked = 0;
  for (int k = 0; k < 300; ++k) {
    const VectorXd w = test::random_vector(rng, 2, 2.0);
    const double y = measurement(w, rng);
    OnlineGpOutput with_sample = gp.output();  // a copy, before the offer
    const long evicted = gp.counters().evicted;
    const SampleStatus status = gp.offer(w, y);
    ASSERT_LE(gp.output().size(), settings.budget);
    if (gp.counters().evicted == evicted) continue;
    ASSERT_EQ(status, SampleStatus::admitted);
    // The row that left: the first where the kept rows (in order) differ from the old ones.
    const RowMatrixX<double> old_inputs = with_sample.inputs();
    const RowMatrixX<double> now = gp.output().inputs();
    Index left = settings.budget - 1;
    for (Index t = 0; t + 1 < settings.budget; ++t)
      if (now.row(t) != old_inputs.row(t)) {
        left = t;
        break;
      }
    ASSERT_TRUE(now.row(settings.budget - 1) == w.transpose());
    // The same choice by refits: the old points and the new one, each old point left out.
    ASSERT_EQ(with_sample.add(w, y), OnlineStatus::success);
    double smallest = INFINITY;
    for (Index t = 0; t < settings.budget; ++t)
      smallest = std::min(smallest, leave_one_out_variance(with_sample, t));
    EXPECT_LE(leave_one_out_variance(with_sample, left), smallest * (1 + 1e-9))
        << "sample " << k << " evicted point " << left;
    ++evictions_checked;
  }
  EXPECT_GT(evictions_checked, 10);
  const SampleCounters& c = gp.counters();
  EXPECT_EQ(static_cast<double>(c.offered), counted(c));
  EXPECT_EQ(c.admitted - c.evicted, gp.output().size());
  EXPECT_GT(c.not_informative, 0);
  std::mt19937_64 check_rng(13);
  expect_output_matches_batch(gp.output(), check_rng);
}

// Offers of every kind (admitted with and without eviction, uninformative, NaN, outliers).
TEST(BudgetedGpOutput, OfferDoesNotAllocate) {
  std::mt19937_64 rng(14);
  BudgetSettings settings;
  settings.budget = 30;
  BudgetedGpOutput gp(quiet_output(rng, 5), settings);
  const int steps = 400;
  RowMatrixX<double> samples(steps, 2);
  VectorXd values(steps);
  for (int k = 0; k < steps; ++k) {
    const VectorXd w = test::random_vector(rng, 2, 2.0);
    samples.row(k) = w.transpose();
    values[k] = k % 10 == 3 ? NAN : k % 10 == 7 ? 100.0 : measurement(w, rng);
  }
  Eigen::internal::set_is_malloc_allowed(false);
  const long n = test::allocations_during([&] {
    for (int k = 0; k < steps; ++k) gp.offer(samples.row(k).transpose(), values[k]);
  });
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_EQ(n, 0);
  const SampleCounters& c = gp.counters();
  EXPECT_EQ(c.not_finite, steps / 10);
  EXPECT_EQ(c.outliers, steps / 10);
  EXPECT_GT(c.evicted, 0);
  EXPECT_GT(c.not_informative, 0);
}

}  // namespace
}  // namespace gpmpc
