// Sparse dictionary by greedy maximum posterior variance (paper §5.1.3).
//
// Greedy selection by largest posterior variance is a pivoted Cholesky factorisation of the
// noisy Gram matrix K̃ = K_se + σv²I, stopped early: after choosing S, the residual diagonal
// of K̃ at a point x ∉ S is σg² + σv² − kₛ(x)ᵀ(Kₛ + σv²I)⁻¹kₛ(x), i.e. its latent posterior
// variance plus σv². Each step costs one kernel column and one rank-1 update.
//
// The same factor gives the dictionary GP's mean at every point outside S: with G the factor's
// rows and L its rows at S (the Cholesky factor of Kₛ + σv²I), kₛ(x)ᵀ(Kₛ + σv²I)⁻¹yₛ = G(x)·c
// with c = L⁻¹yₛ, one more entry of c per step. So the gap to the reference's mean costs O(N)
// per step.
#include "gpmpc/gp/dictionary.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>

#include "gpmpc/gp/gp_output.hpp"

extern "C" {
void dpotrf_(const char* uplo, const int* n, double* a, const int* lda, int* info);
void dpotri_(const char* uplo, const int* n, double* a, const int* lda, int* info);
}

namespace gpmpc {
namespace {

void check_settings(const DictionarySettings& s) {
  if (s.max_size < 0) throw std::invalid_argument("max_size must be >= 0");
  if (!(s.variance_threshold >= 0)) throw std::invalid_argument("variance_threshold must be >= 0");
  if (!(s.accuracy_tolerance >= 0))
    throw std::invalid_argument(
        "accuracy_tolerance must be >= 0 (infinity: no accuracy condition)");
  if (!(s.time_budget > 0)) throw std::invalid_argument("time_budget must be > 0 seconds");
  if (s.reference_size < 1) throw std::invalid_argument("reference_size must be >= 1");
}

void check_data(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                const Eigen::Ref<const VectorXd>& targets, const SeArdHyperparameters& hyper) {
  hyper.validate();
  if (inputs.cols() != hyper.input_dim())
    throw std::invalid_argument("inputs have " + std::to_string(inputs.cols()) +
                                " columns but lengthscales has " +
                                std::to_string(hyper.input_dim()) + " entries");
  if (targets.size() != inputs.rows())
    throw std::invalid_argument("inputs has " + std::to_string(inputs.rows()) +
                                " rows but targets has " + std::to_string(targets.size()) +
                                " entries");
  if (!inputs.allFinite()) throw std::invalid_argument("inputs contain NaN or Inf");
  if (!targets.allFinite()) throw std::invalid_argument("targets contain NaN or Inf");
}

/// The GP on the reference points (all points, or a seeded subset): its posterior mean and
/// latent variance at each of them.
struct Reference {
  std::vector<Index> points;  // rows of the inputs, ascending
  VectorXd mean, variance;
};

std::vector<Index> reference_points(Index n, const DictionarySettings& settings) {
  std::vector<Index> points(static_cast<std::size_t>(n));
  std::iota(points.begin(), points.end(), Index(0));
  if (n > settings.reference_size) {
    std::mt19937_64 rng(settings.seed);
    std::shuffle(points.begin(), points.end(), rng);
    points.resize(static_cast<std::size_t>(settings.reference_size));
    std::sort(points.begin(), points.end());
  }
  return points;
}

// At a conditioning point, k(K̃)⁻¹y = (K̃ − σv²I)K̃⁻¹y = y − σv²α, and the latent variance is
// σg² − k(K̃)⁻¹k = σv² − σv⁴(K̃⁻¹)ᵢᵢ. The O(m³) factor and inverse go to LAPACK, as in the
// training (an order of magnitude faster than Eigen's portable kernels at m = 2000).
Reference reference_posterior(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                              const Eigen::Ref<const VectorXd>& targets,
                              const SeArdHyperparameters& hyper,
                              const DictionarySettings& settings) {
  Reference r;
  r.points = reference_points(inputs.rows(), settings);
  const Index m = static_cast<Index>(r.points.size());
  const double noise_var = hyper.noise_variance();
  MatrixXd gram(m, m);
  VectorXd y(m);
  for (Index j = 0; j < m; ++j) {
    const auto xj = inputs.row(r.points[std::size_t(j)]);
    y[j] = targets[r.points[std::size_t(j)]];
    gram(j, j) = hyper.signal_variance() + noise_var;
    for (Index i = j + 1; i < m; ++i)
      gram(i, j) = se_ard_kernel(hyper, inputs.row(r.points[std::size_t(i)]), xj);
  }
  const int size = static_cast<int>(m);
  int info = 0;
  dpotrf_("L", &size, gram.data(), &size, &info);
  if (info != 0)
    throw std::invalid_argument("the Gram matrix of the points is not positive definite");
  VectorXd alpha = gram.triangularView<Eigen::Lower>().solve(y);
  gram.triangularView<Eigen::Lower>().transpose().solveInPlace(alpha);
  r.mean = y - noise_var * alpha;
  dpotri_("L", &size, gram.data(), &size, &info);  // lower triangle of K̃⁻¹
  if (info != 0) throw std::runtime_error("LAPACK dpotri failed");
  r.variance = (noise_var - noise_var * noise_var * gram.diagonal().array()).cwiseMax(0.0);
  return r;
}

/// Sums, over the reference points outside the dictionary, of the squared gap between the
/// dictionary GP's mean and the reference's, and of the reference's variance.
struct Gap {
  double squared_sum = 0, variance_sum = 0;
  Index points = 0;
};

Gap gap_outside(const Reference& reference, const VectorXd& dictionary_mean,
                const std::vector<bool>& chosen) {
  Gap gap;
  for (std::size_t k = 0; k < reference.points.size(); ++k) {
    const Index i = reference.points[k];
    if (chosen[std::size_t(i)]) continue;
    const double d = dictionary_mean[i] - reference.mean[Index(k)];
    gap.squared_sum += d * d;
    gap.variance_sum += reference.variance[Index(k)];
    ++gap.points;
  }
  return gap;
}

// A tolerance of 0 never holds, even where the gap happens to be 0 (zero targets): 0 means
// every point, as a variance threshold of 0 does. Infinity always holds (∞ · 0 would not).
bool accurate(const Gap& gap, double tolerance) {
  if (gap.points == 0 || std::isinf(tolerance)) return true;
  return tolerance > 0 && gap.squared_sum <= tolerance * gap.variance_sum;
}

/// The greedy selection's state: the partial pivoted Cholesky factor G of K̃ (one column per
/// point chosen), the residual diagonal, and the dictionary GP's mean G·c outside the dictionary.
class GreedyFactor {
 public:
  GreedyFactor(const Eigen::Ref<const RowMatrixX<double>>& inputs,
               const Eigen::Ref<const VectorXd>& targets, const SeArdHyperparameters& hyper,
               Index capacity)
      : inputs_(inputs),
        targets_(targets),
        hyper_(hyper),
        factor_(inputs.rows(), capacity),
        residual_(
            VectorXd::Constant(inputs.rows(), hyper.signal_variance() + hyper.noise_variance())),
        weights_(capacity),
        mean_(VectorXd::Zero(inputs.rows())),
        chosen_(static_cast<std::size_t>(inputs.rows()), false) {
    order_.reserve(static_cast<std::size_t>(capacity));
  }

  /// The point outside the dictionary with the largest residual (the first of equals), or −1.
  Index next_pivot() const {
    Index pivot = -1;
    double largest = -1;
    for (Index i = 0; i < residual_.size(); ++i)
      if (!chosen_[std::size_t(i)] && residual_[i] > largest) {
        largest = residual_[i];
        pivot = i;
      }
    return pivot;
  }

  double residual(Index i) const { return residual_[i]; }
  bool full() const { return size() == factor_.cols(); }
  const VectorXd& mean_outside() const { return mean_; }
  const std::vector<bool>& chosen() const { return chosen_; }
  const std::vector<Index>& order() const { return order_; }

  /// Adds `pivot`: one kernel column, one rank-1 update, one more entry of c = L⁻¹yₛ.
  void add(Index pivot) {
    const Index m = size();
    const double pivot_residual = residual_[pivot];
    chosen_[std::size_t(pivot)] = true;
    order_.push_back(pivot);
    auto column = factor_.col(m);
    for (Index i = 0; i < column.size(); ++i)
      column[i] = i == pivot ? hyper_.signal_variance() + hyper_.noise_variance()
                             : se_ard_kernel(hyper_, inputs_.row(i), inputs_.row(pivot));
    column.noalias() -= factor_.leftCols(m) * factor_.row(pivot).head(m).transpose();
    column /= std::sqrt(pivot_residual);
    residual_ -= column.cwiseAbs2();
    weights_[m] =
        (targets_[pivot] - factor_.row(pivot).head(m).dot(weights_.head(m))) / column[pivot];
    mean_ += weights_[m] * column;
  }

 private:
  Index size() const { return static_cast<Index>(order_.size()); }

  const Eigen::Ref<const RowMatrixX<double>>& inputs_;
  const Eigen::Ref<const VectorXd>& targets_;
  const SeArdHyperparameters& hyper_;
  MatrixXd factor_;
  VectorXd residual_;
  VectorXd weights_;  // c = L⁻¹yₛ
  VectorXd mean_;     // G·c: the dictionary GP's mean at the points outside it
  std::vector<bool> chosen_;
  std::vector<Index> order_;
};

}  // namespace

const char* to_string(DictionaryStop stop) {
  switch (stop) {
    case DictionaryStop::conditions:
      return "conditions";
    case DictionaryStop::all_points:
      return "all_points";
    case DictionaryStop::max_size:
      return "max_size";
    case DictionaryStop::time_budget:
      return "time_budget";
    case DictionaryStop::inducing_points:
      return "inducing_points";
  }
  return "unknown";
}

DictionarySelection select_dictionary(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                      const Eigen::Ref<const VectorXd>& targets,
                                      const SeArdHyperparameters& hyper,
                                      const DictionarySettings& settings) {
  check_data(inputs, targets, hyper);
  check_settings(settings);
  const double noise_var = hyper.noise_variance();
  const double stop_below = settings.variance_threshold * hyper.signal_variance();
  const Reference reference = reference_posterior(inputs, targets, hyper, settings);
  const auto start = std::chrono::steady_clock::now();
  const auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };

  GreedyFactor greedy(inputs, targets, hyper, std::min(inputs.rows(), settings.max_size));
  DictionarySelection selection;
  for (;;) {
    const Index pivot = greedy.next_pivot();
    const double largest = pivot < 0 ? 0.0 : greedy.residual(pivot) - noise_var;
    const Gap gap = gap_outside(reference, greedy.mean_outside(), greedy.chosen());
    selection.gap_rms = gap.points > 0 ? std::sqrt(gap.squared_sum / double(gap.points)) : 0.0;
    selection.reference_std =
        gap.points > 0 ? std::sqrt(gap.variance_sum / double(gap.points)) : 0.0;
    selection.left_out = gap.points;
    selection.largest_variance = std::max(largest, 0.0);
    if (pivot < 0) {
      selection.stop = DictionaryStop::all_points;
      break;
    }
    if (largest <= stop_below && accurate(gap, settings.accuracy_tolerance)) {
      selection.stop = DictionaryStop::conditions;
      break;
    }
    if (greedy.full()) {
      selection.stop = DictionaryStop::max_size;
      break;
    }
    if (elapsed() > settings.time_budget) {
      selection.stop = DictionaryStop::time_budget;
      break;
    }
    greedy.add(pivot);
  }
  selection.points = greedy.order();
  selection.reference_size = static_cast<Index>(reference.points.size());
  return selection;
}

VectorXd posterior_variance_given(const Eigen::Ref<const RowMatrixX<double>>& dictionary,
                                  const SeArdHyperparameters& hyper,
                                  const Eigen::Ref<const RowMatrixX<double>>& points) {
  const GpOutput gp(hyper, dictionary, VectorXd::Zero(dictionary.rows()));
  if (points.cols() != gp.input_dim())
    throw std::invalid_argument("points have " + std::to_string(points.cols()) +
                                " columns but the GP has input dimension " +
                                std::to_string(gp.input_dim()));
  VectorXd variance(points.rows()), work(gp.size());
  for (Index i = 0; i < points.rows(); ++i)
    variance[i] = gp.variance(points.row(i).transpose(), Noise::exclude, work);
  return variance;
}

}  // namespace gpmpc
