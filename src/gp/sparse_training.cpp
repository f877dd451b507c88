// Sparse (inducing-point) GP training: L-BFGS-B on the objective of sparse_gp.cpp over the
// log-hyperparameters (and the inducing inputs), from k-means or greedy-dictionary inducing
// inputs, inside the boxes of the full GP's training.
#include "gpmpc/gp/sparse_training.hpp"

#include <LBFGSB.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "gpmpc/gp/dictionary.hpp"
#include "training_box.hpp"

namespace gpmpc {

const char* to_string(InducingInit init) {
  switch (init) {
    case InducingInit::kmeans:
      return "kmeans";
    case InducingInit::greedy_dictionary:
      return "greedy_dictionary";
  }
  return "unknown";
}

namespace {

/// k-means++ seeding (each next centre a row drawn with probability ∝ its squared distance
/// to the nearest centre so far) and `iterations` Lloyd steps, on the inputs divided by their
/// spreads so that every input counts alike. A cluster that empties keeps its centre.
RowMatrixX<double> kmeans_centres(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                  const VectorXd& spreads, Index m, int iterations,
                                  std::uint64_t seed) {
  const Index n = inputs.rows();
  const RowMatrixX<double> z = inputs * spreads.cwiseInverse().asDiagonal();
  RowMatrixX<double> centres(m, z.cols());
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<Index> first_row(0, n - 1);
  centres.row(0) = z.row(first_row(rng));
  VectorXd nearest = (z.rowwise() - centres.row(0)).rowwise().squaredNorm();
  for (Index k = 1; k < m; ++k) {
    // m ≤ the distinct rows, so some row is away from every centre: the total is > 0.
    const double total = nearest.sum();
    double draw = std::uniform_real_distribution<double>(0, total)(rng);
    Index row = 0;
    while (row < n - 1 && (draw -= nearest[row]) >= 0) ++row;
    while (nearest[row] == 0) row = (row + 1) % n;  // rounding at the end of the scan
    centres.row(k) = z.row(row);
    nearest = nearest.cwiseMin((z.rowwise() - centres.row(k)).rowwise().squaredNorm());
  }

  std::vector<Index> cluster(static_cast<std::size_t>(n), -1);
  for (int iteration = 0; iteration < iterations; ++iteration) {
    bool changed = false;
    for (Index i = 0; i < n; ++i) {
      Index best = 0;
      (centres.rowwise() - z.row(i)).rowwise().squaredNorm().minCoeff(&best);
      changed |= cluster[std::size_t(i)] != best;
      cluster[std::size_t(i)] = best;
    }
    if (!changed) break;
    RowMatrixX<double> sums = RowMatrixX<double>::Zero(m, z.cols());
    VectorXd counts = VectorXd::Zero(m);
    for (Index i = 0; i < n; ++i) {
      sums.row(cluster[std::size_t(i)]) += z.row(i);
      counts[cluster[std::size_t(i)]] += 1;
    }
    for (Index k = 0; k < m; ++k)
      if (counts[k] > 0) centres.row(k) = sums.row(k) / counts[k];
  }
  return centres * spreads.asDiagonal();
}

/// Exactly m rows of the distinct inputs, chosen greedily by largest posterior variance at
/// `hyper` (select_dictionary() with neither stop condition, so that only max_size stops it,
/// and a one-point reference, which it then does not need).
RowMatrixX<double> greedy_centres(const MergedData& merged, const SeArdHyperparameters& hyper,
                                  Index m) {
  DictionarySettings settings;
  settings.accuracy_tolerance = 0;
  settings.variance_threshold = 0;
  settings.max_size = m;
  settings.time_budget = std::numeric_limits<double>::infinity();
  settings.reference_size = 1;
  const DictionarySelection selection =
      select_dictionary(merged.inputs, merged.targets, hyper, settings);
  RowMatrixX<double> centres(m, merged.inputs.cols());
  for (Index k = 0; k < m; ++k)
    centres.row(k) = merged.inputs.row(selection.points[std::size_t(k)]);
  return centres;
}

void check_sparse_settings(const SparseTrainingSettings& settings, Index rows) {
  detail::check_settings(settings.training);
  if (settings.inducing < 1)
    throw std::invalid_argument("inducing (the number M of inducing inputs) must be >= 1, not " +
                                std::to_string(settings.inducing));
  if (settings.inducing > rows)
    throw std::invalid_argument("inducing (M = " + std::to_string(settings.inducing) +
                                ") exceeds the " + std::to_string(rows) +
                                " rows of data; M must be at most N");
  if (settings.kmeans_iterations < 0) throw std::invalid_argument("kmeans_iterations must be >= 0");
}

/// −(the sparse objective) as L-BFGS-B minimises it, over p = (log θ, U row by row if the
/// inducing inputs move); remembers the best point it saw, so that a line-search failure still
/// yields the best parameters found.
class NegativeSparseObjective {
 public:
  NegativeSparseObjective(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                          const Eigen::Ref<const VectorXd>& targets,
                          const RowMatrixX<double>& initial_inducing,
                          const SparseTrainingSettings& settings)
      : x_(inputs), y_(targets), inducing_(initial_inducing), settings_(settings) {}

  double operator()(const VectorXd& p, VectorXd& grad) {
    const Index dim = x_.cols(), m = inducing_.rows();
    const SeArdHyperparameters hyper = detail::from_log(p.head(dim + 2));
    if (settings_.optimize_inducing)
      inducing_ = Eigen::Map<const RowMatrixX<double>>(p.data() + dim + 2, m, dim);
    VectorXd hyper_gradient;
    RowMatrixX<double> inducing_gradient;
    double f;
    try {
      f = -sparse_log_likelihood(x_, y_, inducing_, hyper, settings_.approximation, &hyper_gradient,
                                 settings_.optimize_inducing ? &inducing_gradient : nullptr);
    } catch (const std::runtime_error&) {
      // Outside the region where Kuu + jitter factorises: a barrier to the line search.
      ++calls_;
      grad.setZero(p.size());
      return std::numeric_limits<double>::max();
    }
    grad.resize(p.size());
    grad.head(dim + 2) = -hyper_gradient;
    if (settings_.optimize_inducing)
      grad.tail(m * dim) = -Eigen::Map<const VectorXd>(inducing_gradient.data(), m * dim);
    if (calls_++ == 0) first_value = f;
    ++evaluations;
    if (f < best_value) {
      best_value = f;
      best_point = p;
    }
    return f;
  }

  /// The inducing inputs at a parameter vector.
  RowMatrixX<double> inducing_at(const VectorXd& p) const {
    if (!settings_.optimize_inducing) return inducing_;
    const Index dim = x_.cols();
    return Eigen::Map<const RowMatrixX<double>>(p.data() + dim + 2, inducing_.rows(), dim);
  }

  double first_value = std::numeric_limits<double>::quiet_NaN();  ///< At the first start.
  double best_value = std::numeric_limits<double>::infinity();
  VectorXd best_point;
  int evaluations = 0;

 private:
  const Eigen::Ref<const RowMatrixX<double>>& x_;
  const Eigen::Ref<const VectorXd>& y_;
  RowMatrixX<double> inducing_;
  const SparseTrainingSettings& settings_;
  int calls_ = 0;
};

}  // namespace

SparseTrainingResult train_sparse_hyperparameters(
    const Eigen::Ref<const RowMatrixX<double>>& inputs, const Eigen::Ref<const VectorXd>& targets,
    const SparseTrainingSettings& settings) {
  detail::check_data(inputs, targets);
  check_sparse_settings(settings, inputs.rows());
  const MergedData merged = merge_duplicate_inputs(inputs, targets);
  const VectorXd spreads = detail::checked_input_spreads(merged, settings.training);
  const Index m = settings.inducing, dim = inputs.cols();
  if (m > merged.inputs.rows())
    throw std::invalid_argument("inducing (M = " + std::to_string(m) + ") exceeds the " +
                                std::to_string(merged.inputs.rows()) +
                                " distinct input points of the data; M must be at most that");

  // The start and box of train_hyperparameters() on every row.
  const double scale =
      detail::target_scale(targets, detail::standard_deviation(targets), settings.training);
  const detail::LogBox box = detail::log_box(spreads, scale, settings.training);
  const RowMatrixX<double> initial =
      settings.init == InducingInit::kmeans
          ? kmeans_centres(inputs, spreads, m, settings.kmeans_iterations, settings.training.seed)
          : greedy_centres(merged, detail::from_log(box.start), m);

  // Parameters p = (log θ, U row by row if the inducing inputs move, inside the inputs' box).
  const Index size = dim + 2 + (settings.optimize_inducing ? m * dim : 0);
  VectorXd start(size), lower(size), upper(size);
  start.head(dim + 2) = box.start;
  lower.head(dim + 2) = box.lower;
  upper.head(dim + 2) = box.upper;
  if (settings.optimize_inducing)
    for (Index k = 0; k < m; ++k) {
      start.segment(dim + 2 + k * dim, dim) = initial.row(k).transpose();
      lower.segment(dim + 2 + k * dim, dim) = inputs.colwise().minCoeff().transpose();
      upper.segment(dim + 2 + k * dim, dim) = inputs.colwise().maxCoeff().transpose();
    }

  NegativeSparseObjective objective(inputs, targets, initial, settings);
  LBFGSpp::LBFGSBParam<double> param;
  param.max_iterations = settings.training.max_iterations;
  param.epsilon = settings.training.gradient_tolerance * double(inputs.rows());  // ∇ grows with N
  param.epsilon_rel = 0;
  param.past = 1;
  param.delta = 1e-10;
  LBFGSpp::LBFGSBSolver<double> solver(param);
  std::mt19937_64 rng(settings.training.seed);
  std::normal_distribution<double> normal;
  for (int start_index = 0; start_index <= settings.training.restarts; ++start_index) {
    VectorXd p = start;
    if (start_index > 0)
      for (Index k = 0; k < dim + 2; ++k) p[k] += normal(rng);  // θ only; U starts as it was
    p = p.cwiseMax(lower).cwiseMin(upper);
    double f = 0;
    try {
      solver.minimize(objective, p, f, lower, upper);
    } catch (const std::exception&) {
      // The line search gave up (typically at a flat optimum): the best point seen stands.
    }
  }
  if (objective.best_point.size() == 0)
    throw std::runtime_error(
        "sparse training failed: Kuu + jitter was not positive definite at any start");

  SparseTrainingResult result;
  result.hyperparameters = detail::from_log(objective.best_point.head(dim + 2));
  result.inducing = objective.inducing_at(objective.best_point);
  result.log_likelihood = -objective.best_value;
  result.initial_log_likelihood = -objective.first_value;
  result.evaluations = objective.evaluations;
  result.signal_std_floor = box.signal_floor;
  result.noise_std_floor = box.noise_floor;
  result.posterior = sparse_posterior(inputs, targets, result.inducing, result.hyperparameters,
                                      settings.approximation);
  return result;
}

}  // namespace gpmpc
