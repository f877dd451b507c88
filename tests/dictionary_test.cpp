// Sparse dictionary by greedy maximum posterior variance (§5.1.3).
#include "gpmpc/gp/dictionary.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "gpmpc/gp/gp_output.hpp"

namespace gpmpc {
namespace {

RowMatrixX<double> random_points(Index n, Index d, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(-2, 2);
  RowMatrixX<double> x(n, d);
  for (Index i = 0; i < n; ++i)
    for (Index k = 0; k < d; ++k) x(i, k) = uniform(rng);
  return x;
}

RowMatrixX<double> rows_of(const RowMatrixX<double>& x, const std::vector<Index>& rows) {
  RowMatrixX<double> out(Index(rows.size()), x.cols());
  for (std::size_t k = 0; k < rows.size(); ++k) out.row(Index(k)) = x.row(rows[k]);
  return out;
}

const SeArdHyperparameters kHyper{1.2, (VectorXd(2) << 0.6, 1.1).finished(), 0.05};

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// The variance rule alone: no accuracy condition.
DictionarySettings variance_rule(double threshold, Index max_size) {
  DictionarySettings options;
  options.accuracy_tolerance = kInfinity;
  options.variance_threshold = threshold;
  options.max_size = max_size;
  return options;
}

VectorXd smooth_targets(const RowMatrixX<double>& x, double noise, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0, noise);
  VectorXd y(x.rows());
  for (Index i = 0; i < x.rows(); ++i) y[i] = std::sin(2 * x(i, 0)) * x(i, 1) + normal(rng);
  return y;
}

std::vector<Index> chosen_points(const RowMatrixX<double>& x, const VectorXd& y,
                                 const DictionarySettings& options) {
  return select_dictionary(x, y, kHyper, options).points;
}

TEST(Dictionary, MeetsItsThresholdOnTheFullSet) {
  const RowMatrixX<double> x = random_points(600, 2, 1);
  const DictionarySettings options = variance_rule(1e-2, 600);
  const DictionarySelection selection = select_dictionary(x, VectorXd::Zero(600), kHyper, options);
  const std::vector<Index>& chosen = selection.points;
  ASSERT_LT(chosen.size(), 600u);  // stopped by the threshold, not by the size
  EXPECT_EQ(selection.stop, DictionaryStop::conditions);
  const VectorXd var = posterior_variance_given(rows_of(x, chosen), kHyper, x);
  EXPECT_LE(var.maxCoeff(), options.variance_threshold * kHyper.signal_variance() + 1e-10);
  // No point twice.
  std::vector<Index> sorted = chosen;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_EQ(std::adjacent_find(sorted.begin(), sorted.end()), sorted.end());
}

TEST(Dictionary, EachStepTakesTheLargestPosteriorVariance) {
  // Reference: recompute the posterior of every point from scratch (GpOutput's Cholesky).
  const RowMatrixX<double> x = random_points(150, 2, 2);
  const DictionarySelection selection =
      select_dictionary(x, smooth_targets(x, 0.05, 2), kHyper, variance_rule(0, 25));
  const std::vector<Index>& chosen = selection.points;
  ASSERT_EQ(chosen.size(), 25u);
  EXPECT_EQ(selection.stop, DictionaryStop::max_size);
  for (std::size_t k = 1; k < chosen.size(); ++k) {
    const std::vector<Index> before(chosen.begin(), chosen.begin() + std::ptrdiff_t(k));
    const VectorXd var = posterior_variance_given(rows_of(x, before), kHyper, x);
    EXPECT_NEAR(var[chosen[k]], var.maxCoeff(), 1e-10) << "step " << k;
  }
}

TEST(Dictionary, RespectsMaxSizeAndSkipsDuplicates) {
  RowMatrixX<double> x = random_points(40, 2, 3);
  x.bottomRows(20) = x.topRows(20);  // every point twice
  const VectorXd y = VectorXd::Zero(40);
  // Given its twin, a point's latent variance is σg²σv²/(σg²+σv²) ≈ 2.5e-3 < 1e-2·σg².
  DictionarySettings options = variance_rule(1e-2, 1000);
  EXPECT_LE(chosen_points(x, y, options).size(), 20u);
  options.max_size = 5;
  EXPECT_EQ(chosen_points(x, y, options).size(), 5u);
  options.max_size = -1;
  EXPECT_THROW(chosen_points(x, y, options), std::invalid_argument);
}

// The gap and the reference's standard deviation, computed directly: the GP on every point
// and the GP on the dictionary (GpOutput's own Cholesky factorisations), at the points left out.
struct DirectGap {
  double gap_rms = 0, reference_std = 0;
};

DirectGap direct_gap(const RowMatrixX<double>& x, const VectorXd& y,
                     const std::vector<Index>& chosen) {
  const GpOutput every(kHyper, x, y);
  VectorXd dictionary_targets(Index(chosen.size()));
  for (std::size_t k = 0; k < chosen.size(); ++k) dictionary_targets[Index(k)] = y[chosen[k]];
  const GpOutput dictionary(kHyper, rows_of(x, chosen), dictionary_targets);
  double gap = 0, variance = 0;
  Index left_out = 0;
  for (Index i = 0; i < x.rows(); ++i) {
    if (std::find(chosen.begin(), chosen.end(), i) != chosen.end()) continue;
    const VectorXd xi = x.row(i).transpose();
    gap += std::pow(dictionary.mean(xi) - every.mean(xi), 2);
    variance += every.variance(xi, Noise::exclude);
    ++left_out;
  }
  return {std::sqrt(gap / double(left_out)), std::sqrt(variance / double(left_out))};
}

TEST(Dictionary, StopsAtTheFirstSizeWithinTheAccuracyTolerance) {
  const RowMatrixX<double> x = random_points(300, 2, 4);
  const VectorXd y = smooth_targets(x, 0.05, 4);
  DictionarySettings options;
  options.variance_threshold = 1;  // the accuracy condition alone
  const DictionarySelection selection = select_dictionary(x, y, kHyper, options);
  ASSERT_EQ(selection.stop, DictionaryStop::conditions);
  const std::vector<Index>& chosen = selection.points;
  ASSERT_GT(chosen.size(), 2u);
  ASSERT_LT(chosen.size(), 300u);
  EXPECT_EQ(selection.reference_size, 300);
  EXPECT_EQ(selection.left_out, Index(300 - chosen.size()));

  // The same quantities by other factorisations: rounding of order ε·cond(K + σv²I) relative,
  // cond ≤ 1 + 300 σg²/σv² ≈ 2e5 here, so 1e-8 holds with a margin of 100.
  const DirectGap at_stop = direct_gap(x, y, chosen);
  EXPECT_NEAR(selection.gap_rms, at_stop.gap_rms, 1e-8 * at_stop.gap_rms);
  EXPECT_NEAR(selection.reference_std, at_stop.reference_std, 1e-8 * at_stop.reference_std);
  EXPECT_LE(at_stop.gap_rms * at_stop.gap_rms,
            options.accuracy_tolerance * at_stop.reference_std * at_stop.reference_std);
  // One point fewer was not accurate enough: the selection did not stop late.
  const DirectGap before = direct_gap(x, y, {chosen.begin(), chosen.end() - 1});
  EXPECT_GT(before.gap_rms * before.gap_rms,
            options.accuracy_tolerance * before.reference_std * before.reference_std);
}

TEST(Dictionary, BothConditionsMustHold) {
  const RowMatrixX<double> x = random_points(300, 2, 5);
  const VectorXd y = smooth_targets(x, 0.05, 5);
  DictionarySettings accuracy;
  accuracy.variance_threshold = 1;
  DictionarySettings variance = variance_rule(1e-3, 500);
  DictionarySettings both = accuracy;
  both.variance_threshold = variance.variance_threshold;
  const std::size_t by_accuracy = chosen_points(x, y, accuracy).size();
  const std::size_t by_variance = chosen_points(x, y, variance).size();
  ASSERT_NE(by_accuracy, by_variance);  // else the test could not tell AND from OR
  EXPECT_EQ(chosen_points(x, y, both).size(), std::max(by_accuracy, by_variance));
}

TEST(Dictionary, ZeroToleranceOrThresholdTakesEveryPoint) {
  const RowMatrixX<double> x = random_points(60, 2, 6);
  DictionarySettings options;
  options.accuracy_tolerance = 0;
  for (const VectorXd& y : {VectorXd(smooth_targets(x, 0.05, 6)), VectorXd(VectorXd::Zero(60))}) {
    const DictionarySelection selection = select_dictionary(x, y, kHyper, options);
    EXPECT_EQ(selection.points.size(), 60u);
    EXPECT_EQ(selection.stop, DictionaryStop::all_points);
    EXPECT_EQ(selection.left_out, 0);
    EXPECT_EQ(selection.gap_rms, 0.0);
  }
  EXPECT_EQ(chosen_points(x, smooth_targets(x, 0.05, 6), variance_rule(0, 500)).size(), 60u);
}

TEST(Dictionary, ReferenceOnASeededSubset) {
  const RowMatrixX<double> x = random_points(400, 2, 7);
  const VectorXd y = smooth_targets(x, 0.05, 7);
  DictionarySettings options;
  options.reference_size = 150;
  const DictionarySelection a = select_dictionary(x, y, kHyper, options);
  EXPECT_EQ(a.reference_size, 150);
  EXPECT_LE(a.left_out, 150);
  EXPECT_EQ(select_dictionary(x, y, kHyper, options).points, a.points);  // seeded
}

TEST(Dictionary, TimeBudgetStopsTheSelection) {
  // 2000 greedy steps of O(N · m) cannot all fit in a microsecond.
  const RowMatrixX<double> x = random_points(2000, 2, 8);
  DictionarySettings options = variance_rule(0, 2000);
  options.reference_size = 10;
  options.time_budget = 1e-6;
  const DictionarySelection selection = select_dictionary(x, VectorXd::Zero(2000), kHyper, options);
  EXPECT_EQ(selection.stop, DictionaryStop::time_budget);
  EXPECT_LT(selection.points.size(), 2000u);
}

TEST(Dictionary, RefusesBadSettingsAndData) {
  const RowMatrixX<double> x = random_points(20, 2, 9);
  const VectorXd y = VectorXd::Zero(20);
  auto refused = [&](DictionarySettings options, const std::string& text) {
    try {
      select_dictionary(x, y, kHyper, options);
      ADD_FAILURE() << "no std::invalid_argument for " << text;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    }
  };
  DictionarySettings options;
  options.accuracy_tolerance = -1;
  refused(options, "accuracy_tolerance must be >= 0");
  options.accuracy_tolerance = std::nan("");
  refused(options, "accuracy_tolerance must be >= 0");
  options = {};
  options.variance_threshold = std::nan("");
  refused(options, "variance_threshold must be >= 0");
  options = {};
  options.time_budget = 0;
  refused(options, "time_budget must be > 0");
  options = {};
  options.reference_size = 0;
  refused(options, "reference_size must be >= 1");
  EXPECT_THROW(select_dictionary(x, VectorXd::Zero(19), kHyper), std::invalid_argument);
  VectorXd bad = y;
  bad[3] = std::nan("");
  EXPECT_THROW(select_dictionary(x, bad, kHyper), std::invalid_argument);
}

}  // namespace
}  // namespace gpmpc
