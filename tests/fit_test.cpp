// Fitting on degenerate data: every case is a refusal naming its cause and column, or a
// documented floor under which the model is the prior far from the data (docs/fitting.md).
#include "gpmpc/gp/fit.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "gpmpc/gp/se_ard_kernel.hpp"
#include "support/fit_family.hpp"

namespace gpmpc {
namespace {

// Runs `f`, expecting a TrainingDataError about (role, column) whose message contains `text`.
template <typename F>
void expect_data_error(F&& f, TrainingDataError::Role role, Index column, const std::string& text) {
  try {
    f();
    ADD_FAILURE() << "no TrainingDataError";
  } catch (const TrainingDataError& e) {
    EXPECT_EQ(e.role(), role) << e.what();
    EXPECT_EQ(e.column(), column) << e.what();
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  }
}

// Runs `f`, expecting std::invalid_argument whose message contains `text`.
template <typename F>
void expect_invalid(F&& f, const std::string& text) {
  try {
    f();
    ADD_FAILURE() << "no std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  }
}

RowMatrixX<double> uniform_inputs(Index n, Index d, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  RowMatrixX<double> x(n, d);
  for (Index i = 0; i < n; ++i)
    for (Index k = 0; k < d; ++k) x(i, k) = u(rng);
  return x;
}

// y = sin(2 x0) + x1/2 + noise.
VectorXd smooth_targets(const RowMatrixX<double>& x, double noise, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0, noise);
  VectorXd y(x.rows());
  for (Index i = 0; i < x.rows(); ++i) y[i] = std::sin(2 * x(i, 0)) + 0.5 * x(i, 1) + normal(rng);
  return y;
}

// The posterior at a point far from every dictionary point (100 lengthscales beyond the
// data in every input): its latent variance must be the prior's σg², its mean the prior's 0.
void expect_prior_far_away(const GpOutput& gp) {
  const SeArdHyperparameters& h = gp.hyperparameters();
  VectorXd far(gp.input_dim());
  for (Index d = 0; d < far.size(); ++d)
    far[d] = gp.inputs().col(d).minCoeff() - 100 * h.lengthscales[d];
  EXPECT_NEAR(gp.variance(far, Noise::exclude), h.signal_variance(), 1e-9 * h.signal_variance());
  EXPECT_NEAR(gp.variance(far, Noise::include), h.signal_variance() + h.noise_variance(),
              1e-9 * h.signal_variance());
  EXPECT_NEAR(gp.mean(far), 0.0, 1e-9 * h.signal_std);
}

// ---------------------------------------------------------------------------------------------
// Refusals.

TEST(FitDegenerate, OneRowIsRefusedAsTooFewPoints) {
  const RowMatrixX<double> x = (RowMatrixX<double>(1, 2) << 0.3, -0.2).finished();
  const VectorXd y = VectorXd::Constant(1, 0.204);
  expect_invalid([&] { fit_output(x, y); },
                 "only 1 distinct input point in 1 row; at least 2 are needed");
}

TEST(FitDegenerate, IdenticalRowsAreMergedAndThenTooFew) {
  const RowMatrixX<double> x = RowMatrixX<double>::Constant(50, 2, 0.25);
  const VectorXd y = VectorXd::LinSpaced(50, 0.0, 1.0);
  expect_invalid([&] { fit_model(x, y); },
                 "only 1 distinct input point in 50 rows (49 repeated rows merged)");
  // About the inputs, so about no output in particular.
  try {
    fit_model(x, MatrixXd::Random(50, 2));
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("only 1 distinct", 0), 0u) << e.what();
  }
}

TEST(FitDegenerate, FewerPointsThanMinPointsAreRefused) {
  const RowMatrixX<double> x = uniform_inputs(4, 2, 1);
  const VectorXd y = smooth_targets(x, 0.01, 2);
  FitSettings options;
  options.training.min_points = 5;
  expect_invalid([&] { fit_output(x, y, options); }, "only 4 distinct input points in 4 rows");
  options.training.min_points = 4;
  EXPECT_NO_THROW(fit_output(x, y, options));
}

TEST(FitDegenerate, ConstantInputColumnIsRefusedNamingIt) {
  RowMatrixX<double> x = uniform_inputs(30, 3, 3);
  const VectorXd y = smooth_targets(x, 0.01, 4);
  x.col(1).setConstant(2.5);
  expect_data_error([&] { fit_model(x, y); }, TrainingDataError::Role::input, 1,
                    "input column 1 is constant (every row holds 2.5)");
  // Variation at the level of rounding is no variation.
  x.col(1) = VectorXd::Constant(30, 1e6) + 1e-9 * VectorXd::LinSpaced(30, 0, 1);
  expect_data_error([&] { train_hyperparameters(x, y); }, TrainingDataError::Role::input, 1,
                    "is constant");
}

TEST(FitDegenerate, ZeroTargetIsRefusedNamingTheOutput) {
  const RowMatrixX<double> x = uniform_inputs(30, 2, 5);
  MatrixXd y(30, 3);
  y.col(0) = smooth_targets(x, 0.01, 6);
  y.col(1) = smooth_targets(x, 0.01, 7);
  y.col(2).setZero();
  expect_data_error([&] { fit_model(x, y); }, TrainingDataError::Role::target, 2,
                    "target column 2 is zero in every row");
}

TEST(FitDegenerate, SpreadsBeyondTheDoubleRangeAreRefusedNamingTheColumn) {
  const RowMatrixX<double> x = uniform_inputs(30, 2, 8);
  const VectorXd y = smooth_targets(x, 0.01, 9);
  RowMatrixX<double> huge = x;
  huge.col(0) *= 1e300;
  expect_data_error([&] { fit_model(huge, y); }, TrainingDataError::Role::input, 0,
                    "input column 0 has a spread (standard deviation) of ");
  RowMatrixX<double> tiny = x;
  tiny.col(1) *= 1e-120;
  expect_data_error([&] { fit_model(tiny, y); }, TrainingDataError::Role::input, 1,
                    "outside the supported [1e-100, 1e+100]");
  expect_data_error([&] { fit_model(x, MatrixXd(1e200 * y)); }, TrainingDataError::Role::target, 0,
                    "has a scale");
  expect_data_error([&] { fit_model(x, MatrixXd(1e-200 * y)); }, TrainingDataError::Role::target, 0,
                    "rescale the column");
}

TEST(FitDegenerate, BadFloorOptionsAreRefused) {
  const RowMatrixX<double> x = uniform_inputs(10, 2, 10);
  const VectorXd y = smooth_targets(x, 0.01, 11);
  TrainingSettings o;
  o.min_signal_std = -1;
  EXPECT_THROW(train_hyperparameters(x, y, o), std::invalid_argument);
  o = {};
  o.min_signal_ratio = 0;
  EXPECT_THROW(train_hyperparameters(x, y, o), std::invalid_argument);
  o = {};
  o.min_lengthscale_ratio = 10;
  o.max_lengthscale_ratio = 1;
  EXPECT_THROW(train_hyperparameters(x, y, o), std::invalid_argument);
  o = {};
  o.min_points = 1;
  EXPECT_THROW(train_hyperparameters(x, y, o), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// Floors.

// y ≡ c: the model is the constant c near the data and the prior far from it.
TEST(FitDegenerate, ConstantTargetGivesAFlatModelAndThePriorFarAway) {
  const RowMatrixX<double> x = uniform_inputs(30, 2, 12);
  const double c = 0.7;
  const VectorXd y = VectorXd::Constant(30, c);
  OutputFitReport report;
  const GpOutput gp = fit_output(x, y, {}, &report);
  const SeArdHyperparameters& h = gp.hyperparameters();
  EXPECT_NEAR(h.noise_std, 1e-3 * c, 1e-9);  // at its floor min_noise_ratio · |c|
  EXPECT_DOUBLE_EQ(report.noise_std_floor, 1e-3 * c);
  EXPECT_GE(h.signal_std, report.signal_std_floor);
  for (Index i = 0; i < 30; i += 7) EXPECT_NEAR(gp.mean(x.row(i).transpose()), c, 1e-4 * c);
  EXPECT_NEAR(gp.mean(Eigen::Vector2d(0.3, -0.2)), c, 1e-3 * c);
  expect_prior_far_away(gp);
}

// For y ≡ c and lengthscales → ∞, K_se → σg²11ᵀ and the likelihood is maximised at
// σg² = c² − σv²/N. With a noise floor well above σg²Δ²/ℓ² (the departure from 11ᵀ at the
// lengthscale bound 1e3 · spread), the fit finds that σg to 1 %.
TEST(FitDegenerate, ConstantTargetHasTheClosedFormSignalStd) {
  const RowMatrixX<double> x = uniform_inputs(30, 2, 12);
  const double c = 0.7;
  const VectorXd y = VectorXd::Constant(30, c);
  TrainingSettings options;
  options.min_noise_ratio = 0.1;
  const TrainingResult r = train_hyperparameters(x, y, options);
  const double closed_form = std::sqrt(c * c - r.hyperparameters.noise_variance() / 30);
  EXPECT_NEAR(r.hyperparameters.signal_std, closed_form, 1e-2 * closed_form);
  EXPECT_NEAR(r.hyperparameters.noise_std, 0.1 * c, 1e-12);  // the likelihood wants it smaller
}

// y ≡ 0 with min_signal_std = s: the likelihood prefers σg as small as allowed, so σg = s; the
// model predicts 0 near the data and the prior N(0, s²) far from it.
TEST(FitDegenerate, ZeroTargetWithASignalFloorFitsThePriorOfThatFloor) {
  const RowMatrixX<double> x = uniform_inputs(30, 2, 13);
  const VectorXd y = VectorXd::Zero(30);
  FitSettings options;
  options.training.min_signal_std = 0.2;
  OutputFitReport report;
  const GpOutput gp = fit_output(x, y, options, &report);
  EXPECT_NEAR(gp.hyperparameters().signal_std, 0.2, 1e-12);
  EXPECT_NEAR(gp.hyperparameters().noise_std, 2e-4, 1e-12);
  EXPECT_EQ(report.signal_std_floor, 0.2);
  EXPECT_NEAR(report.far_variance, 0.04, 1e-9);
  EXPECT_EQ(gp.mean(Eigen::Vector2d(0.3, -0.2)), 0.0);
  EXPECT_LT(gp.variance(x.row(0).transpose()), 1e-3 * 0.04);  // known at the data
  expect_prior_far_away(gp);
}

// Targets without signal: the likelihood drives σg down; it stops at min_signal_ratio · std y.
TEST(FitDegenerate, NoiseOnlyTargetStopsAtTheSignalFloor) {
  const RowMatrixX<double> x = uniform_inputs(200, 2, 14);
  std::mt19937_64 rng(15);
  std::normal_distribution<double> normal;
  VectorXd y(200);
  for (Index i = 0; i < 200; ++i) y[i] = normal(rng);
  const double y_std = std::sqrt((y.array() - y.mean()).square().sum() / 199);
  FitSettings options;
  options.training.min_signal_ratio = 0.1;
  // Lengthscales far below the points' spacing would explain white noise as signal just as
  // well: keep them above it so the noise is noise.
  options.training.min_lengthscale_ratio = 0.3;
  OutputFitReport report;
  const GpOutput gp = fit_output(x, y, options, &report);
  EXPECT_NEAR(report.signal_std_floor, 0.1 * y_std, 1e-12);
  EXPECT_NEAR(gp.hyperparameters().signal_std, report.signal_std_floor,
              1e-12 * report.signal_std_floor);
  EXPECT_NEAR(gp.hyperparameters().noise_std, y_std, 0.05 * y_std);
  expect_prior_far_away(gp);
}

// ---------------------------------------------------------------------------------------------
// Duplicated rows.

TEST(MergeDuplicateInputs, MatchesABruteForceGrouping) {
  RowMatrixX<double> x(7, 2);
  x << 1, 2, 0, 0, 1, 2, 3, 1, -0.0, 0.0, 1, 2, 3, 1.5;
  const VectorXd y = (VectorXd(7) << 1, 5, 2, 4, 6, 6, 7).finished();
  const MergedData m = merge_duplicate_inputs(x, y);
  ASSERT_EQ(m.inputs.rows(), 4);
  EXPECT_EQ(m.duplicates(), 3);
  // Points in the order of their first row: (1,2) rows 0,2,5; (0,0) rows 1,4; (3,1); (3,1.5).
  EXPECT_EQ(m.inputs.row(0), Eigen::RowVector2d(1, 2));
  EXPECT_EQ(m.inputs.row(1), Eigen::RowVector2d(0, 0));
  EXPECT_EQ(m.inputs.row(2), Eigen::RowVector2d(3, 1));
  EXPECT_EQ(m.inputs.row(3), Eigen::RowVector2d(3, 1.5));
  EXPECT_EQ(m.counts, Eigen::Vector4d(3, 2, 1, 1));
  EXPECT_DOUBLE_EQ(m.targets[0], 3.0);
  EXPECT_DOUBLE_EQ(m.targets[1], 5.5);
  EXPECT_DOUBLE_EQ(m.scatter[0], 4 + 1 + 9);
  EXPECT_DOUBLE_EQ(m.scatter[1], 0.25 + 0.25);
  EXPECT_EQ(m.scatter[2], 0.0);
}

struct RepeatedData {
  RowMatrixX<double> x;
  VectorXd y;
  Index distinct = 0;
};

// How far two evaluations of the log marginal likelihood (4) on the same rows may differ by
// rounding alone, e.g. the merged-duplicates form against the dense one, or LAPACK with another
// thread count: to first order a backward error ‖δK‖ ≤ n·ε·‖K‖ of the Cholesky factor moves
// log det K by at most n·ε·κ(K)·n and yᵀK⁻¹y by n·ε·κ(K)·yᵀK⁻¹y (κ the condition number).
double likelihood_rounding_bound(const RowMatrixX<double>& x, const VectorXd& y,
                                 const SeArdHyperparameters& hyper) {
  const Index n = x.rows();
  MatrixXd k(n, n);
  for (Index i = 0; i < n; ++i)
    for (Index j = 0; j < n; ++j) k(i, j) = se_ard_kernel(hyper, x.row(i), x.row(j));
  k.diagonal().array() += hyper.noise_std * hyper.noise_std;
  const Eigen::SelfAdjointEigenSolver<MatrixXd> eig(k);
  const double kappa = eig.eigenvalues().maxCoeff() / eig.eigenvalues().minCoeff();
  const double data_fit = y.dot(k.llt().solve(y));
  const double eps = std::numeric_limits<double>::epsilon();
  return double(n) * eps * kappa * (double(n) + data_fit);
}

// 40 distinct points, each logged 1 to 4 times with fresh noise, rows shuffled.
RepeatedData repeated_rows(std::uint64_t seed) {
  const RowMatrixX<double> points = uniform_inputs(40, 2, seed);
  std::mt19937_64 rng(seed + 1);
  std::uniform_int_distribution<int> copies(1, 4);
  std::normal_distribution<double> noise(0, 0.1);
  std::vector<Index> rows;
  for (Index p = 0; p < 40; ++p)
    for (int c = copies(rng); c > 0; --c) rows.push_back(p);
  std::shuffle(rows.begin(), rows.end(), rng);
  RepeatedData d{RowMatrixX<double>(Index(rows.size()), 2), VectorXd(Index(rows.size())), 40};
  for (std::size_t r = 0; r < rows.size(); ++r) {
    d.x.row(Index(r)) = points.row(rows[r]);
    d.y[Index(r)] = std::sin(2 * points(rows[r], 0)) + 0.5 * points(rows[r], 1) + noise(rng);
  }
  return d;
}

// The merged likelihood (means with noise σv²/count plus the scatter) is the likelihood of the
// rows: the optimum it finds has the dense likelihood of all rows and a zero dense gradient.
TEST(FitDegenerate, DuplicatedRowsAreMergedWithTheLikelihoodOfAllRows) {
  const RepeatedData d = repeated_rows(16);
  const Index n = d.x.rows();
  const TrainingResult r = train_hyperparameters(d.x, d.y);
  EXPECT_EQ(r.duplicates_merged, n - d.distinct);
  EXPECT_EQ(r.points_used, d.distinct);
  VectorXd gradient;
  const double dense = log_marginal_likelihood(d.x, d.y, r.hyperparameters, &gradient);
  EXPECT_NEAR(r.log_marginal_likelihood, dense,
              likelihood_rounding_bound(d.x, d.y, r.hyperparameters));
  for (Index j = 0; j < gradient.size(); ++j)
    EXPECT_LE(std::abs(gradient[j]), 1e-5 * double(n)) << "log-parameter " << j;
  // The noise is learned from the repeated rows: close to the 0.1 it was drawn with.
  EXPECT_NEAR(r.hyperparameters.noise_std, 0.1, 0.03);
}

TEST(FitDegenerate, DuplicatedRowsGiveAModelOfTheirMeans) {
  const RepeatedData d = repeated_rows(17);
  OutputFitReport report;
  const GpOutput gp = fit_output(d.x, d.y, {}, &report);
  EXPECT_EQ(report.duplicates_merged, d.x.rows() - d.distinct);
  EXPECT_LE(report.dictionary_size, d.distinct);
  // No point twice in the dictionary.
  EXPECT_EQ(merge_duplicate_inputs(gp.inputs(), gp.targets()).duplicates(), 0);
  // Next to the data the mean is within 4 posterior standard deviations of the function (the
  // merged points keep the noise of one row, so the posterior is if anything too wide).
  const MergedData m = merge_duplicate_inputs(d.x, d.y);
  for (Index p = 0; p < m.inputs.rows(); ++p) {
    const VectorXd w = m.inputs.row(p).transpose();
    const double truth = std::sin(2 * w[0]) + 0.5 * w[1];
    EXPECT_NEAR(gp.mean(w), truth, 4 * std::sqrt(gp.variance(w))) << "point " << p;
  }
  expect_prior_far_away(gp);
}

// ---------------------------------------------------------------------------------------------
// Units: the bounds and floors are relative to the data, so a fit in other units is the same
// fit, scaled.

TEST(FitDegenerate, LargeAndSmallUnitsGiveTheScaledFit) {
  const RowMatrixX<double> x = uniform_inputs(40, 2, 18);
  const VectorXd y = smooth_targets(x, 0.02, 19);
  const double sx = 1e50, sy = 1e-40;
  const TrainingResult unit = train_hyperparameters(x, y);
  const TrainingResult scaled = train_hyperparameters(sx * x, sy * y);
  // log p changes by the Jacobian −N log sy; the optimiser's paths differ by rounding only, so
  // the optimum's likelihood agrees to rounding and θ to the stopping tolerance (a gradient
  // test, which leaves θ free to 1e-4 along the flat directions of log p).
  EXPECT_NEAR(scaled.log_marginal_likelihood + 40 * std::log(sy), unit.log_marginal_likelihood,
              1e-9 * std::abs(unit.log_marginal_likelihood));
  EXPECT_NEAR(scaled.hyperparameters.signal_std / sy, unit.hyperparameters.signal_std,
              1e-4 * unit.hyperparameters.signal_std);
  EXPECT_NEAR(scaled.hyperparameters.noise_std / sy, unit.hyperparameters.noise_std,
              1e-4 * unit.hyperparameters.noise_std);
  for (Index k = 0; k < 2; ++k)
    EXPECT_NEAR(scaled.hyperparameters.lengthscales[k] / sx, unit.hyperparameters.lengthscales[k],
                1e-4 * unit.hyperparameters.lengthscales[k]);
  const GpOutput gp_unit = fit_output(x, y);
  const GpOutput gp = fit_output(sx * x, sy * y);
  const Eigen::Vector2d w(0.3, -0.2);
  EXPECT_NEAR(gp.mean(sx * w) / sy, gp_unit.mean(w), 1e-3 * std::abs(gp_unit.mean(w)));
  expect_prior_far_away(gp);
}

// ---------------------------------------------------------------------------------------------
// The check at the end of every fit.

TEST(CheckPriorFarFromData, AcceptsAFittedModelAndRefusesDegenerateOnes) {
  const RowMatrixX<double> x = uniform_inputs(20, 2, 20);
  const VectorXd y = smooth_targets(x, 0.05, 21);
  const SeArdHyperparameters good{1.0, Eigen::Vector2d(0.5, 0.8), 0.05};
  EXPECT_NEAR(check_prior_far_from_data(GpOutput(good, x, y), 1e-3), 1.0, 1e-12);
  // σg below the floor: the collapse the floors exist against.
  const SeArdHyperparameters collapsed{1.9e-9, Eigen::Vector2d(0.5, 0.8), 1.9e-11};
  expect_invalid([&] { check_prior_far_from_data(GpOutput(collapsed, x, y), 1e-3); },
                 "is below its floor");
  // A lengthscale so large that no point of the doubles is far from the data.
  const SeArdHyperparameters flat{1.0, Eigen::Vector2d(0.5, 1e308), 0.05};
  expect_invalid([&] { check_prior_far_from_data(GpOutput(flat, x, y), 1e-3); },
                 "the fitted model is degenerate");
}

// ---------------------------------------------------------------------------------------------
// Report and progress.

// Per-output dictionary sizes: exact with a zero threshold, each output its own; and the
// dictionary of a size is the greedy choice's first points, as fit_output with that max_size.
TEST(FitDictionarySizes, EachOutputGetsItsOwnSize) {
  const RowMatrixX<double> x = uniform_inputs(80, 2, 5);
  MatrixXd y(x.rows(), 2);
  y.col(0) = smooth_targets(x, 0.05, 6);
  y.col(1) = smooth_targets(x, 0.05, 7).array().square().matrix();
  FitSettings options;
  options.dictionary.variance_threshold = 0;
  options.dictionary_sizes = {12, 5};
  const GpModel model = fit_model(x, y, options);
  EXPECT_EQ(model.output(0).size(), 12);
  EXPECT_EQ(model.output(1).size(), 5);
  FitSettings single = options;
  single.dictionary_sizes.clear();
  single.dictionary.max_size = 5;
  const GpOutput alone = fit_output(x, y.col(1), single);
  EXPECT_EQ(alone.inputs(), model.output(1).inputs());
  options.dictionary_sizes = {12};
  expect_invalid([&] { fit_model(x, y, options); }, "dictionary_sizes has 1 entries");
  options.dictionary_sizes = {12, 0};
  expect_invalid([&] { fit_model(x, y, options); }, "dictionary_sizes[1] must be >= 1");
}

TEST(FitReport, HasOneEntryPerOutputAndProgressBracketsEach) {
  const RepeatedData d = repeated_rows(22);
  MatrixXd y(d.x.rows(), 2);
  y.col(0) = d.y;
  y.col(1) = d.x.col(0).array().square().matrix() + 0.01 * d.y;
  std::vector<std::string> events;
  std::vector<Index> finished_dictionary_sizes;
  FitSettings options;
  options.progress = [&](const FitProgress& p) {
    const bool started = p.stage == FitProgress::Stage::started;
    EXPECT_EQ(p.outputs, 2);
    EXPECT_EQ(p.report == nullptr, started);
    events.push_back((started ? "start " : "finish ") + std::to_string(p.output));
    if (!started) finished_dictionary_sizes.push_back(p.report->dictionary_size);
  };
  FitReport report;
  const GpModel model = fit_model(d.x, y, options, &report);
  EXPECT_EQ(events, (std::vector<std::string>{"start 0", "finish 0", "start 1", "finish 1"}));
  ASSERT_EQ(report.outputs.size(), 2u);
  for (Index i = 0; i < 2; ++i) {
    const OutputFitReport& r = report.outputs[std::size_t(i)];
    const GpOutput& o = model.output(i);
    EXPECT_EQ(r.dictionary_size, o.size());
    EXPECT_EQ(r.gram_condition, o.gram_condition());  // gp_output_test checks it against LU
    EXPECT_LE(r.gram_condition, kMaxGramCondition);
    EXPECT_EQ(finished_dictionary_sizes.at(std::size_t(i)), o.size());
    EXPECT_EQ(r.hyperparameters.signal_std, o.hyperparameters().signal_std);
    EXPECT_EQ(r.hyperparameters.noise_std, o.hyperparameters().noise_std);
    EXPECT_EQ(r.hyperparameters.lengthscales, o.hyperparameters().lengthscales);
    EXPECT_EQ(r.duplicates_merged, d.x.rows() - d.distinct);
    EXPECT_EQ(r.points_used, d.distinct);
    EXPECT_GT(r.evaluations, 0);
    EXPECT_NEAR(r.log_marginal_likelihood,
                log_marginal_likelihood(d.x, y.col(i), r.hyperparameters),
                likelihood_rounding_bound(d.x, y.col(i), r.hyperparameters));
  }
}

// ---------------------------------------------------------------------------------------------
// The default dictionary against the GP on every point, on logs of the family
// (tests/support/fit_family.hpp; docs/fitting.md has the whole family's table).

using test::FamilySpec;
using test::FamilyTarget;

double held_out_rmse(const GpOutput& gp, const test::FamilyLog& log) {
  double sum = 0;
  for (Index p = 0; p < log.test_inputs.rows(); ++p)
    sum += std::pow(gp.mean(log.test_inputs.row(p).transpose()) - log.test_truth[p], 2);
  return std::sqrt(sum / double(log.test_inputs.rows()));
}

// The three logs of the measurement that motivated the default: a Duffing residual, a smooth
// 3-D target and a 1-D trend with a sine, with their absolute noise.
const std::vector<FamilySpec> kDefaultLogs = {{FamilyTarget::duffing, 2, 200, 0, 0.05, 1},
                                              {FamilyTarget::smooth, 3, 600, 0, 0.02, 2},
                                              {FamilyTarget::trend, 1, 400, 0, 0.01, 3}};

// The bound is the default's design target; with these seeds the ratios are 1.00, 1.04 and
// 0.89, and the former default rule (largest variance below 1e-2 σg²) gave 128, 25 and 82.
TEST(FitDefaults, HeldOutErrorWithinAQuarterOfTheEveryPointFit) {
  for (const FamilySpec& spec : kDefaultLogs) {
    const test::FamilyLog log = make_family_log(spec);
    SCOPED_TRACE(test::family_name(spec, log));
    OutputFitReport report;
    const GpOutput fitted = fit_output(log.inputs, log.targets, {}, &report);
    FitSettings every_point;
    every_point.dictionary.accuracy_tolerance = 0;
    const GpOutput every = fit_output(log.inputs, log.targets, every_point);
    ASSERT_EQ(every.size(), spec.rows);
    EXPECT_EQ(report.dictionary_stop, DictionaryStop::conditions);
    EXPECT_LT(report.dictionary_size, spec.rows);
    EXPECT_LE(held_out_rmse(fitted, log), 1.25 * held_out_rmse(every, log));
    EXPECT_FALSE(loses_accuracy(report));
    EXPECT_EQ(accuracy_warning(report), "");
  }
}

// The report's numbers computed directly: the fitted mean at every row, and the GP on every
// (merged) point against the fitted GP at the points the dictionary left out. A log with
// repeated rows and noise a tenth of the spread, whose Gram matrix is well enough conditioned
// for the rounding bound to be small against the numbers checked.
TEST(FitReport, WhatTheDictionaryKeptAgainstADirectComputation) {
  test::FamilyLog log = test::make_family_log({FamilyTarget::smooth, 2, 200, 0.1, 0, 4});
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0, log.noise_std);
  for (Index i = 180; i < 200; ++i) {  // the first 20 inputs logged again, with fresh noise
    log.inputs.row(i) = log.inputs.row(i - 180);
    log.targets[i] =
        test::family_function(FamilyTarget::smooth, log.inputs.row(i).transpose()) + noise(rng);
  }
  OutputFitReport report;
  const GpOutput fitted = fit_output(log.inputs, log.targets, {}, &report);
  double rows = 0;
  for (Index i = 0; i < log.inputs.rows(); ++i)
    rows += std::pow(fitted.mean(log.inputs.row(i).transpose()) - log.targets[i], 2);
  EXPECT_NEAR(report.rows_rmse, std::sqrt(rows / double(log.inputs.rows())),
              1e-12 * report.rows_rmse);

  const SeArdHyperparameters& h = report.hyperparameters;
  const MergedData merged = merge_duplicate_inputs(log.inputs, log.targets);
  const GpOutput every(h, merged.inputs, merged.targets);
  double gap = 0, variance = 0;
  Index held_out = 0;
  for (Index i = 0; i < merged.inputs.rows(); ++i) {
    const VectorXd xi = merged.inputs.row(i).transpose();
    bool in_dictionary = false;
    for (Index t = 0; t < fitted.size(); ++t)
      in_dictionary = in_dictionary || fitted.inputs().row(t) == merged.inputs.row(i);
    if (in_dictionary) continue;
    gap += std::pow(fitted.mean(xi) - every.mean(xi), 2);
    variance += every.variance(xi, Noise::exclude);
    ++held_out;
  }
  EXPECT_EQ(report.held_out, held_out);
  ASSERT_GT(held_out, 0);
  EXPECT_EQ(merged.inputs.rows(), 180);
  EXPECT_EQ(report.held_out, merged.inputs.rows() - report.dictionary_size);
  EXPECT_EQ(report.reference_size, merged.inputs.rows());
  // Both means are solves with the noisy Gram matrix: rounding of order ε·cond·max|y|.
  MatrixXd gram(merged.inputs.rows(), merged.inputs.rows());
  for (Index i = 0; i < gram.rows(); ++i)
    for (Index j = 0; j < gram.cols(); ++j)
      gram(i, j) = se_ard_kernel(h, merged.inputs.row(i), merged.inputs.row(j)) +
                   (i == j ? h.noise_variance() : 0.0);
  const VectorXd eigenvalues = Eigen::SelfAdjointEigenSolver<MatrixXd>(gram).eigenvalues();
  const double rounding = 100 * std::numeric_limits<double>::epsilon() *
                          (eigenvalues.maxCoeff() / eigenvalues.minCoeff()) *
                          merged.targets.cwiseAbs().maxCoeff();
  ASSERT_LT(rounding, 1e-3 * report.reference_std);  // else the check below says nothing
  EXPECT_NEAR(report.reference_gap, std::sqrt(gap / double(held_out)), rounding);
  EXPECT_NEAR(report.reference_std, std::sqrt(variance / double(held_out)), rounding);
}

// A dictionary cut short by max_size loses more than the noise explains: the warning says so,
// and names the sparse GP as the way to use every row.
TEST(FitReport, WarnsWhenTheDictionaryLosesMoreThanTheNoiseExplains) {
  const test::FamilyLog log = make_family_log(kDefaultLogs[0]);
  FitSettings capped;
  capped.dictionary.max_size = 5;
  OutputFitReport report;
  fit_output(log.inputs, log.targets, capped, &report);
  EXPECT_EQ(report.dictionary_stop, DictionaryStop::max_size);
  EXPECT_TRUE(loses_accuracy(report));
  const std::string warning = accuracy_warning(report);
  EXPECT_NE(warning.find("the dictionary of 5 points loses more than the noise explains"),
            std::string::npos)
      << warning;
  EXPECT_NE(warning.find("stopped at max_size"), std::string::npos) << warning;
  EXPECT_NE(warning.find("sparse GP on inducing points"), std::string::npos) << warning;
  EXPECT_EQ(warning.find('\n'), std::string::npos);  // one line

  // Cut short less: within the noise, but above the default's accuracy (half the std).
  capped.dictionary.max_size = 178;
  fit_output(log.inputs, log.targets, capped, &report);
  ASSERT_FALSE(loses_accuracy(report));
  ASSERT_GT(report.reference_gap, 0.5 * report.reference_std);
  EXPECT_NE(accuracy_warning(report).find(
                "the dictionary of 178 points is less accurate than the default asks"),
            std::string::npos)
      << accuracy_warning(report);
  EXPECT_NE(accuracy_warning(report).find("sparse GP on inducing points"), std::string::npos);

  // The former default rule, asked for explicitly: its own conditions let it lose.
  FitSettings variance_only;
  variance_only.dictionary.accuracy_tolerance = std::numeric_limits<double>::infinity();
  variance_only.dictionary.variance_threshold = 1e-2;
  fit_output(log.inputs, log.targets, variance_only, &report);
  EXPECT_EQ(report.dictionary_stop, DictionaryStop::conditions);
  EXPECT_NE(accuracy_warning(report).find("lower accuracy_tolerance"), std::string::npos)
      << accuracy_warning(report);
}

}  // namespace
}  // namespace gpmpc
