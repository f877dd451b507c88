// Sparse (inducing-point) GP training on a log too large for the dictionary GP: 20 000 rows of
// f(x) = sin(x₁) + cos(x₂)·x₃/2 + exp(−x₄²) at inputs uniform in [−2, 2]⁴, with Gaussian noise
// of standard deviation 0.3 (seed 1), and 2 000 held-out inputs with the noiseless f (seed 2).
// For M = 50, 100 and 200 inducing inputs it fits VFE and FITC (default settings: k-means
// initialisation, hyperparameters only) and prints a markdown table: the fit's wall-clock time
// (initialisation, training and posterior) and the held-out RMSE of the posterior mean against
// the noiseless f; beside them the dictionary GP of M points (select_dictionary() taking
// exactly M points, then GpOutput) at the VFE-trained hyperparameters. Two more tables, for
// VFE: the two initialisations of the inducing inputs, and the inducing inputs optimised with
// the hyperparameters.
//
//   build/release/benchmarks/sparse_fit            the three tables
//   build/release/benchmarks/sparse_fit --quick    M = 50 only
//
// Run it with OPENBLAS_NUM_THREADS=1 for a timing that does not depend on the cores free.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "gpmpc/gp/dictionary.hpp"
#include "gpmpc/gp/gp_output.hpp"
#include "gpmpc/gp/sparse_training.hpp"

namespace {

using gpmpc::Index;
using gpmpc::RowMatrixX;
using gpmpc::SeArdHyperparameters;
using gpmpc::VectorXd;

constexpr Index kRows = 20000, kTestRows = 2000, kInputs = 4;
constexpr double kNoiseStd = 0.3;

double truth(const Eigen::Ref<const VectorXd>& x) {
  return std::sin(x[0]) + std::cos(x[1]) * x[2] / 2 + std::exp(-x[3] * x[3]);
}

RowMatrixX<double> uniform_inputs(Index rows, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> uniform(-2, 2);
  RowMatrixX<double> x(rows, kInputs);
  for (Index i = 0; i < rows; ++i)
    for (Index k = 0; k < kInputs; ++k) x(i, k) = uniform(rng);
  return x;
}

struct Log {
  RowMatrixX<double> x, test_x;
  VectorXd y, test_truth;
};

Log make_log() {
  Log log;
  std::mt19937_64 rng(1);
  log.x = uniform_inputs(kRows, rng);
  std::normal_distribution<double> noise(0, kNoiseStd);
  log.y.resize(kRows);
  for (Index i = 0; i < kRows; ++i) log.y[i] = truth(log.x.row(i).transpose()) + noise(rng);
  std::mt19937_64 test_rng(2);
  log.test_x = uniform_inputs(kTestRows, test_rng);
  log.test_truth.resize(kTestRows);
  for (Index i = 0; i < kTestRows; ++i) log.test_truth[i] = truth(log.test_x.row(i).transpose());
  return log;
}

template <typename Mean>
double held_out_rmse(const Log& log, const Mean& mean) {
  double sum = 0;
  for (Index i = 0; i < kTestRows; ++i) {
    const double e = mean(VectorXd(log.test_x.row(i).transpose())) - log.test_truth[i];
    sum += e * e;
  }
  return std::sqrt(sum / double(kTestRows));
}

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

struct Fit {
  gpmpc::SparseTrainingResult result;
  double seconds = 0, rmse = 0;
};

Fit fit(const Log& log, Index m, gpmpc::SparseApproximation approximation, gpmpc::InducingInit init,
        bool optimize_inducing = false) {
  gpmpc::SparseTrainingSettings settings;
  settings.inducing = m;
  settings.approximation = approximation;
  settings.init = init;
  settings.optimize_inducing = optimize_inducing;
  Fit f;
  const auto start = std::chrono::steady_clock::now();
  f.result = gpmpc::train_sparse_hyperparameters(log.x, log.y, settings);
  f.seconds = seconds_since(start);
  f.rmse =
      held_out_rmse(log, [&](const VectorXd& w) { return f.result.posterior.predict_mean(w); });
  return f;
}

// The dictionary GP of exactly m points, greedily by largest posterior variance.
double dictionary_rmse(const Log& log, Index m, const SeArdHyperparameters& hyper) {
  gpmpc::DictionarySettings settings;
  settings.accuracy_tolerance = 0;
  settings.variance_threshold = 0;
  settings.max_size = m;
  settings.time_budget = std::numeric_limits<double>::infinity();
  const gpmpc::DictionarySelection chosen = gpmpc::select_dictionary(log.x, log.y, hyper, settings);
  RowMatrixX<double> x(m, kInputs);
  VectorXd y(m);
  for (Index k = 0; k < m; ++k) {
    x.row(k) = log.x.row(chosen.points[std::size_t(k)]);
    y[k] = log.y[chosen.points[std::size_t(k)]];
  }
  const gpmpc::GpOutput gp(hyper, x, y);
  return held_out_rmse(log, [&](const VectorXd& w) { return gp.mean(w); });
}

void print_hyper(const char* name, const gpmpc::SparseTrainingResult& r) {
  const SeArdHyperparameters& h = r.hyperparameters;
  std::printf(
      "  %s: sigma_g %.3f, lengthscales %.3f %.3f %.3f %.3f, sigma_v %.4f, bound %.1f, "
      "%d evaluations\n",
      name, h.signal_std, h.lengthscales[0], h.lengthscales[1], h.lengthscales[2],
      h.lengthscales[3], h.noise_std, r.log_likelihood, r.evaluations);
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::string(argv[1]) == "--quick";
  const std::vector<Index> sizes =
      quick ? std::vector<Index>{50} : std::vector<Index>{50, 100, 200};
  const Log log = make_log();
  std::printf("%ld rows, %ld held-out points, D = %ld, noise std %.1f\n\n", long(kRows),
              long(kTestRows), long(kInputs), kNoiseStd);
  std::printf(
      "| M | VFE: fit (s) | VFE: RMSE | FITC: fit (s) | FITC: RMSE | dictionary GP of M "
      "points: RMSE |\n|---|---|---|---|---|---|\n");
  std::vector<Fit> vfe_fits;
  std::vector<std::string> details;
  for (const Index m : sizes) {
    const Fit vfe = fit(log, m, gpmpc::SparseApproximation::vfe, gpmpc::InducingInit::kmeans);
    const Fit fitc = fit(log, m, gpmpc::SparseApproximation::fitc, gpmpc::InducingInit::kmeans);
    const double dictionary = dictionary_rmse(log, m, vfe.result.hyperparameters);
    std::printf("| %ld | %.1f | %.4f | %.1f | %.4f | %.4f |\n", long(m), vfe.seconds, vfe.rmse,
                fitc.seconds, fitc.rmse, dictionary);
    std::fflush(stdout);
    std::printf("  M = %ld\n", long(m));
    print_hyper("VFE", vfe.result);
    print_hyper("FITC", fitc.result);
    vfe_fits.push_back(vfe);
  }

  std::printf(
      "\nVFE, initial inducing inputs:\n\n| M | k-means: fit (s) | k-means: RMSE | "
      "greedy dictionary: fit (s) | greedy dictionary: RMSE |\n|---|---|---|---|---|\n");
  for (std::size_t k = 0; k < sizes.size(); ++k) {
    const Fit greedy =
        fit(log, sizes[k], gpmpc::SparseApproximation::vfe, gpmpc::InducingInit::greedy_dictionary);
    std::printf("| %ld | %.1f | %.4f | %.1f | %.4f |\n", long(sizes[k]), vfe_fits[k].seconds,
                vfe_fits[k].rmse, greedy.seconds, greedy.rmse);
    std::fflush(stdout);
  }

  std::printf(
      "\nVFE, inducing inputs optimised too (optimize_inducing, from k-means):\n\n| M | "
      "fit (s) | RMSE | evaluations |\n|---|---|---|---|\n");
  for (const Index m : sizes) {
    const Fit moved = fit(log, m, gpmpc::SparseApproximation::vfe, gpmpc::InducingInit::kmeans,
                          /*optimize_inducing=*/true);
    std::printf("| %ld | %.1f | %.4f | %d |\n", long(m), moved.seconds, moved.rmse,
                moved.result.evaluations);
    std::fflush(stdout);
  }
  return 0;
}
