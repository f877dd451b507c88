// Sparse dictionary by greedy maximum posterior variance (§5.1.3).
#include "gpmpc/gp/dictionary.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>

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

TEST(Dictionary, MeetsItsThresholdOnTheFullSet) {
  const RowMatrixX<double> x = random_points(600, 2, 1);
  DictionarySettings options;
  options.variance_threshold = 1e-2;
  options.max_size = 600;
  const std::vector<Index> chosen = select_dictionary(x, kHyper, options);
  ASSERT_LT(chosen.size(), 600u);  // stopped by the threshold, not by the size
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
  DictionarySettings options;
  options.variance_threshold = 0;
  options.max_size = 25;
  const std::vector<Index> chosen = select_dictionary(x, kHyper, options);
  ASSERT_EQ(chosen.size(), 25u);
  for (std::size_t k = 1; k < chosen.size(); ++k) {
    const std::vector<Index> before(chosen.begin(), chosen.begin() + std::ptrdiff_t(k));
    const VectorXd var = posterior_variance_given(rows_of(x, before), kHyper, x);
    EXPECT_NEAR(var[chosen[k]], var.maxCoeff(), 1e-10) << "step " << k;
  }
}

TEST(Dictionary, RespectsMaxSizeAndSkipsDuplicates) {
  RowMatrixX<double> x = random_points(40, 2, 3);
  x.bottomRows(20) = x.topRows(20);  // every point twice
  DictionarySettings options;
  // Given its twin, a point's latent variance is σg²σv²/(σg²+σv²) ≈ 2.5e-3 < 1e-2·σg².
  options.variance_threshold = 1e-2;
  options.max_size = 1000;
  const std::vector<Index> chosen = select_dictionary(x, kHyper, options);
  EXPECT_LE(chosen.size(), 20u);
  options.max_size = 5;
  EXPECT_EQ(select_dictionary(x, kHyper, options).size(), 5u);
  options.max_size = -1;
  EXPECT_THROW(select_dictionary(x, kHyper, options), std::invalid_argument);
}

}  // namespace
}  // namespace gpmpc
