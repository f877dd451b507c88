// Hyperparameter training: log marginal likelihood (4), its analytic gradient, L-BFGS-B, on
// data whose repeated input rows are merged, with the refusals and floors of docs/fitting.md.
//
// The O(N³) work (Cholesky factor and inverse of K) goes to LAPACK (OpenBLAS): it is an order
// of magnitude faster than Eigen's portable kernels at N = 2000, which is what keeps training
// on a few thousand points within a minute.
#include "gpmpc/gp/training.hpp"

#include <LBFGSB.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "training_box.hpp"

extern "C" {
void dpotrf_(const char* uplo, const int* n, double* a, const int* lda, int* info);
void dpotri_(const char* uplo, const int* n, double* a, const int* lda, int* info);
}

namespace gpmpc {
namespace {

constexpr double kLog2Pi = 1.8378770664093454835606594728112;

/// Spread, root mean square and largest magnitude of a column, computed on the column divided
/// by its largest magnitude so that neither squares of 1e300 nor of 1e-300 leave the doubles.
struct ColumnScale {
  double spread = 0, rms = 0, max_abs = 0;
  bool constant() const { return spread <= kConstantTolerance * max_abs; }
};
ColumnScale column_scale(const Eigen::Ref<const VectorXd>& v) {
  ColumnScale c;
  c.max_abs = v.size() ? v.cwiseAbs().maxCoeff() : 0.0;
  if (!(c.max_abs > 0)) return c;
  const VectorXd u = v / c.max_abs;
  c.spread = c.max_abs * detail::standard_deviation(u);
  c.rms = c.max_abs * std::sqrt(u.squaredNorm() / double(u.size()));
  return c;
}

std::string number(double x) {
  std::ostringstream s;
  s << std::setprecision(6) << x;
  return s.str();
}

bool in_supported_range(double spread) {
  return spread >= kSmallestSpread && spread <= kLargestSpread;
}
std::string supported_range() {
  return "the supported [" + number(kSmallestSpread) + ", " + number(kLargestSpread) + "]";
}

}  // namespace

namespace detail {

void check_data(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                const Eigen::Ref<const VectorXd>& targets) {
  if (inputs.rows() != targets.size())
    throw std::invalid_argument("inputs has " + std::to_string(inputs.rows()) +
                                " rows but targets has " + std::to_string(targets.size()));
  if (inputs.rows() == 0) throw std::invalid_argument("no training data");
  if (inputs.cols() == 0) throw std::invalid_argument("inputs have no columns");
  if (!inputs.allFinite()) throw std::invalid_argument("training inputs contain NaN or Inf");
  if (!targets.allFinite()) throw std::invalid_argument("training targets contain NaN or Inf");
}

/// Log-hyperparameters θ = (log σg, log ℓ1..ℓD, log σv) ↔ hyperparameters.
SeArdHyperparameters from_log(const VectorXd& theta) {
  const Index d = theta.size() - 2;
  return {std::exp(theta[0]), theta.segment(1, d).array().exp().matrix(), std::exp(theta[d + 1])};
}
VectorXd to_log(const SeArdHyperparameters& h) {
  VectorXd theta(h.input_dim() + 2);
  theta << std::log(h.signal_std), h.lengthscales.array().log().matrix(), std::log(h.noise_std);
  return theta;
}

double standard_deviation(const Eigen::Ref<const VectorXd>& v) {
  if (v.size() < 2) return 0;
  return std::sqrt((v.array() - v.mean()).square().sum() / double(v.size() - 1));
}

void check_settings(const TrainingSettings& o) {
  if (o.max_points < 2) throw std::invalid_argument("max_points must be >= 2");
  if (o.max_iterations < 1) throw std::invalid_argument("max_iterations must be >= 1");
  if (o.restarts < 0) throw std::invalid_argument("restarts must be >= 0");
  if (o.min_points < 2) throw std::invalid_argument("min_points must be >= 2");
  if (!(o.min_noise_ratio > 0 && o.min_noise_ratio < 10))
    throw std::invalid_argument("min_noise_ratio must be in (0, 10)");
  if (!(o.min_signal_ratio > 0 && o.min_signal_ratio <= 1))
    throw std::invalid_argument("min_signal_ratio must be in (0, 1]");
  if (!(o.min_signal_std == 0 || in_supported_range(o.min_signal_std)))
    throw std::invalid_argument("min_signal_std must be 0 or in " + supported_range());
  if (!(o.min_lengthscale_ratio > 0 && o.max_lengthscale_ratio >= o.min_lengthscale_ratio &&
        std::isfinite(o.max_lengthscale_ratio) && o.max_lengthscale_ratio <= 1e6))
    throw std::invalid_argument(
        "the lengthscale ratios must satisfy 0 < min_lengthscale_ratio <= max_lengthscale_ratio "
        "<= 1e6");
}

/// Refuses too few distinct points and inputs that are constant or out of range; returns the
/// spread of every input over the distinct points.
VectorXd checked_input_spreads(const MergedData& data, const TrainingSettings& settings) {
  const Index m = data.inputs.rows();
  if (m < settings.min_points)
    throw std::invalid_argument(
        "only " + std::to_string(m) + " distinct input point" + (m == 1 ? "" : "s") + " in " +
        std::to_string(data.rows) + (data.rows == 1 ? " row" : " rows") +
        (data.duplicates() > 0 ? " (" + std::to_string(data.duplicates()) + " repeated rows merged)"
                               : std::string()) +
        "; at least " + std::to_string(settings.min_points) + " are needed to fit a GP");
  VectorXd spreads(data.inputs.cols());
  for (Index k = 0; k < data.inputs.cols(); ++k) {
    const ColumnScale c = column_scale(data.inputs.col(k));
    if (c.constant())
      throw TrainingDataError(TrainingDataError::Role::input, k,
                              "is constant (every row holds " + number(data.inputs(0, k)) +
                                  "): its lengthscale cannot be learned from these data; leave "
                                  "the column out or log data in which it varies");
    if (!in_supported_range(c.spread))
      throw TrainingDataError(TrainingDataError::Role::input, k,
                              "has a spread (standard deviation) of " + number(c.spread) +
                                  ", outside " + supported_range() + "; rescale the column");
    spreads[k] = c.spread;
  }
  return spreads;
}

double target_scale(const Eigen::Ref<const VectorXd>& targets, double row_spread,
                    const TrainingSettings& settings) {
  const ColumnScale all = column_scale(targets);
  const double data_scale = all.constant() ? all.rms : all.spread;
  if (data_scale == 0 && settings.min_signal_std == 0)
    throw TrainingDataError(TrainingDataError::Role::target, 0,
                            "is zero in every row: the size of its variation cannot be learned; "
                            "give a floor for the signal_std (TrainingSettings::min_signal_std)");
  if (data_scale > kLargestSpread ||
      (data_scale > 0 && data_scale < kSmallestSpread && settings.min_signal_std == 0))
    throw TrainingDataError(TrainingDataError::Role::target, 0,
                            "has a scale (standard deviation, or root mean square if constant) "
                            "of " +
                                number(data_scale) + ", outside " + supported_range() +
                                "; rescale the column");
  double scale = data_scale;
  if (!all.constant()) {
    scale = row_spread;
    if (!(scale > kConstantTolerance * all.max_abs)) scale = all.spread;
  }
  return std::max(scale, settings.min_signal_std);
}

LogBox log_box(const Eigen::Ref<const VectorXd>& input_spreads, double scale,
               const TrainingSettings& settings) {
  const Index d = input_spreads.size();
  LogBox box;
  box.signal_floor = std::max(settings.min_signal_std, settings.min_signal_ratio * scale);
  box.noise_floor = settings.min_noise_ratio * scale;
  SeArdHyperparameters start{scale, input_spreads, 0.1 * scale};
  box.lower.resize(d + 2);
  box.upper.resize(d + 2);
  for (Index k = 0; k < d; ++k) {
    box.lower[1 + k] = std::log(settings.min_lengthscale_ratio * input_spreads[k]);
    box.upper[1 + k] = std::log(settings.max_lengthscale_ratio * input_spreads[k]);
  }
  box.lower[0] = std::log(box.signal_floor);
  box.upper[0] = std::log(1e3 * scale);
  box.lower[d + 1] = std::log(box.noise_floor);
  box.upper[d + 1] = std::log(10.0 * scale);
  box.start = to_log(start).cwiseMax(box.lower).cwiseMin(box.upper);
  return box;
}

}  // namespace detail

namespace {

using detail::check_data;
using detail::check_settings;
using detail::checked_input_spreads;
using detail::from_log;
using detail::standard_deviation;
using detail::to_log;

/// The training subset: distinct points with their counts and the scatter of their rows.
struct Subset {
  RowMatrixX<double> x;
  VectorXd y, noise_weights;  // mean targets; 1/count, the factor of σv² on K's diagonal
  double scatter = 0, log_count_sum = 0;
  Index rows = 0;  // rows the points stand for
};

/// Spread of the targets over the rows a subset stands for (its points' means, counts and
/// scatter pooled); with one row per point, the sample standard deviation of y.
double row_spread(const Subset& s) {
  if (s.rows == s.y.size()) return standard_deviation(s.y);
  if (s.rows < 2) return 0;
  const VectorXd counts = s.noise_weights.cwiseInverse();
  const double mean = counts.dot(s.y) / double(s.rows);
  const double between = counts.dot((s.y.array() - mean).square().matrix());
  return std::sqrt((between + s.scatter) / double(s.rows - 1));
}

/// What the rows merged into the points of a data set add to its likelihood: the points' mean
/// targets have noise σv²/count (`noise_weights` = 1/count) and the rows' deviations from
/// their means, `scatter` in total over `extra_rows` = rows − points degrees of freedom, have
/// noise σv². log_count_sum = Σ log count is the Jacobian of the change to means.
struct RepeatedRows {
  VectorXd noise_weights;
  double scatter = 0, log_count_sum = 0;
  Index extra_rows = 0;
};

/// The marginal likelihood of one data set, with the workspaces that evaluating it needs.
class MarginalLikelihood {
 public:
  MarginalLikelihood(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                     const Eigen::Ref<const VectorXd>& targets, RepeatedRows repeated)
      : x_(inputs),
        y_(targets),
        n_(inputs.rows()),
        d_(inputs.cols()),
        repeated_(std::move(repeated)) {
    if (repeated_.noise_weights.size() == 0) repeated_.noise_weights = VectorXd::Ones(n_);
    scaled_.resize(n_, d_);
    gram_.resize(n_, n_);
    kernel_.resize(n_, n_);
  }

  /// log p(y | θ) and, if `gradient`, ∂/∂θ (log-hyperparameters).
  double evaluate(const SeArdHyperparameters& hyper, VectorXd* gradient) {
    build_kernel(hyper);
    gram_ = kernel_;
    const double noise_var = hyper.noise_variance();
    gram_.diagonal().array() += noise_var * repeated_.noise_weights.array();

    const int n = static_cast<int>(n_);
    int info = 0;
    dpotrf_("L", &n, gram_.data(), &n, &info);
    if (info != 0)
      throw std::runtime_error("the Gram matrix K is not positive definite (LAPACK dpotrf info " +
                               std::to_string(info) + ")");
    alpha_ = gram_.triangularView<Eigen::Lower>().solve(y_);
    const double data_fit = alpha_.squaredNorm();  // yᵀK⁻¹y = ‖L⁻¹y‖²
    gram_.triangularView<Eigen::Lower>().transpose().solveInPlace(alpha_);  // α = K⁻¹y
    const double log_det = 2.0 * gram_.diagonal().array().log().sum();
    double lml = -0.5 * data_fit - 0.5 * log_det - 0.5 * double(n_) * kLog2Pi;
    if (repeated_.extra_rows > 0)
      lml += -0.5 * repeated_.scatter / noise_var -
             0.5 * double(repeated_.extra_rows) * (kLog2Pi + std::log(noise_var)) -
             0.5 * repeated_.log_count_sum;
    if (gradient) {
      dpotri_("L", &n, gram_.data(), &n, &info);  // lower triangle of K⁻¹
      if (info != 0) throw std::runtime_error("LAPACK dpotri failed");
      *gradient = log_gradient(hyper);
    }
    return lml;
  }

 private:
  // K_se (lower triangle) from the inputs scaled by the lengthscales: one GEMM for the cross
  // products, the squared distances from the norms, then exp.
  void build_kernel(const SeArdHyperparameters& hyper) {
    scaled_ = x_ * hyper.lengthscales.cwiseInverse().asDiagonal();
    norms_ = scaled_.rowwise().squaredNorm();
    kernel_.triangularView<Eigen::Lower>() = scaled_ * scaled_.transpose();
    const double sf2 = hyper.signal_variance();
    for (Index j = 0; j < n_; ++j)
      for (Index i = j; i < n_; ++i) {
        const double sq = std::max(0.0, norms_[i] + norms_[j] - 2.0 * kernel_(i, j));
        kernel_(i, j) = sf2 * std::exp(-0.5 * sq);
      }
    kernel_.diagonal().setConstant(sf2);
  }

  // ∂ log p / ∂θ = ½ tr((ααᵀ − K⁻¹) ∂K/∂θ) = −½ Σᵢⱼ Wᵢⱼ (∂K/∂θ)ᵢⱼ with W = K⁻¹ − ααᵀ, using
  // ∂K/∂log σg = 2K_se, ∂K/∂log ℓd = K_se ∘ Δd²/ℓd², ∂K/∂log σv = 2σv² diag(noise_weights).
  // Lower triangles only: an off-diagonal entry stands for itself and its mirror image. The
  // repeated rows add ∂/∂log σv (−scatter/(2σv²) − extra_rows·log σv) = scatter/σv² − extra.
  VectorXd log_gradient(const SeArdHyperparameters& hyper) {
    VectorXd grad = VectorXd::Zero(d_ + 2);
    double trace_w = 0, sum_wk = 0;
    for (Index j = 0; j < n_; ++j) {
      const double wjj = gram_(j, j) - alpha_[j] * alpha_[j];
      trace_w += wjj * repeated_.noise_weights[j];
      sum_wk += wjj * kernel_(j, j);
      for (Index i = j + 1; i < n_; ++i) {
        // P = W ∘ K_se, stored over K_se (no longer needed after this column).
        const double p = (gram_(i, j) - alpha_[i] * alpha_[j]) * kernel_(i, j);
        kernel_(i, j) = p;
        sum_wk += 2.0 * p;
      }
    }
    for (Index d = 0; d < d_; ++d) {
      double s = 0;
      const auto a = scaled_.col(d);
      for (Index j = 0; j < n_; ++j) {
        const double aj = a[j];
        for (Index i = j + 1; i < n_; ++i) {
          const double diff = a[i] - aj;
          s += kernel_(i, j) * diff * diff;
        }
      }
      grad[1 + d] = -s;  // −½ · 2 (both triangles) · Σ_{i>j}
    }
    grad[0] = -sum_wk;
    grad[d_ + 1] = -hyper.noise_variance() * trace_w;
    if (repeated_.extra_rows > 0)
      grad[d_ + 1] += repeated_.scatter / hyper.noise_variance() - double(repeated_.extra_rows);
    return grad;
  }

  const Eigen::Ref<const RowMatrixX<double>> x_;
  const Eigen::Ref<const VectorXd> y_;
  const Index n_, d_;
  RepeatedRows repeated_;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor> scaled_;
  VectorXd norms_, alpha_;
  MatrixXd gram_;    // K, then its Cholesky factor, then K⁻¹ (lower triangles)
  MatrixXd kernel_;  // K_se, then W ∘ K_se (lower triangles)
};

/// −log p as the objective L-BFGS-B minimises; remembers the best point it saw so that a
/// line-search failure still yields the best hyperparameters found.
class NegativeLogLikelihood {
 public:
  explicit NegativeLogLikelihood(MarginalLikelihood& ml) : ml_(ml) {}
  double operator()(const VectorXd& theta, VectorXd& grad) {
    VectorXd g;
    double f;
    try {
      f = -ml_.evaluate(from_log(theta), &g);
    } catch (const std::runtime_error&) {
      // Outside the region where K factorises: report a barrier to the line search.
      grad.setZero(theta.size());
      return std::numeric_limits<double>::max();
    }
    grad = -g;
    ++evaluations;
    if (f < best_value) {
      best_value = f;
      best_theta = theta;
    }
    return f;
  }
  double best_value = std::numeric_limits<double>::infinity();
  VectorXd best_theta;
  int evaluations = 0;

 private:
  MarginalLikelihood& ml_;
};

}  // namespace

double log_marginal_likelihood(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                               const Eigen::Ref<const VectorXd>& targets,
                               const SeArdHyperparameters& hyper, VectorXd* gradient) {
  check_data(inputs, targets);
  hyper.validate();
  if (hyper.input_dim() != inputs.cols())
    throw std::invalid_argument("lengthscales has " + std::to_string(hyper.input_dim()) +
                                " entries but inputs have " + std::to_string(inputs.cols()) +
                                " columns");
  MarginalLikelihood ml(inputs, targets, RepeatedRows{});
  return ml.evaluate(hyper, gradient);
}

MergedData merge_duplicate_inputs(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                  const Eigen::Ref<const VectorXd>& targets) {
  if (inputs.rows() != targets.size())
    throw std::invalid_argument("inputs has " + std::to_string(inputs.rows()) +
                                " rows but targets has " + std::to_string(targets.size()));
  const Index n = inputs.rows(), d = inputs.cols();
  // Equal rows are adjacent in lexicographic order; a stable sort puts each group's first row
  // first.
  std::vector<Index> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), Index(0));
  const auto less = [&](Index a, Index b) {
    for (Index k = 0; k < d; ++k)
      if (inputs(a, k) != inputs(b, k)) return inputs(a, k) < inputs(b, k);
    return false;
  };
  std::stable_sort(order.begin(), order.end(), less);
  std::vector<Index> first_of(static_cast<std::size_t>(n));  // each row's group, by first row
  for (std::size_t k = 0; k < order.size(); ++k)
    first_of[std::size_t(order[k])] =
        k > 0 && !less(order[k - 1], order[k]) ? first_of[std::size_t(order[k - 1])] : order[k];

  // Points in the order of their first row.
  std::vector<Index> point_of(static_cast<std::size_t>(n), -1);
  Index m = 0;
  for (Index r = 0; r < n; ++r)
    if (first_of[std::size_t(r)] == r) point_of[std::size_t(r)] = m++;
  MergedData out;
  out.rows = n;
  out.inputs.resize(m, d);
  out.targets = VectorXd::Zero(m);
  out.counts = VectorXd::Zero(m);
  out.scatter = VectorXd::Zero(m);
  for (Index r = 0; r < n; ++r) {
    const Index p = point_of[std::size_t(first_of[std::size_t(r)])];
    if (first_of[std::size_t(r)] == r) out.inputs.row(p) = inputs.row(r);
    out.targets[p] += targets[r];
    out.counts[p] += 1;
  }
  out.targets.array() /= out.counts.array();
  for (Index r = 0; r < n; ++r) {
    const Index p = point_of[std::size_t(first_of[std::size_t(r)])];
    out.scatter[p] += (targets[r] - out.targets[p]) * (targets[r] - out.targets[p]);
  }
  return out;
}

void check_training_inputs(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                           const TrainingSettings& settings) {
  const VectorXd no_targets = VectorXd::Zero(inputs.rows());
  check_data(inputs, no_targets);
  check_settings(settings);
  checked_input_spreads(merge_duplicate_inputs(inputs, no_targets), settings);
}

TrainingResult train_hyperparameters(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                     const Eigen::Ref<const VectorXd>& targets,
                                     const TrainingSettings& settings) {
  check_data(inputs, targets);
  check_settings(settings);
  const MergedData merged = merge_duplicate_inputs(inputs, targets);
  const VectorXd spreads = checked_input_spreads(merged, settings);

  std::mt19937_64 rng(settings.seed);
  const Index m_all = merged.inputs.rows(), d = inputs.cols();

  // Subset of data: a seeded random choice of max_points points, kept in their original order.
  std::vector<Index> points(static_cast<std::size_t>(m_all));
  std::iota(points.begin(), points.end(), Index(0));
  if (m_all > settings.max_points) {
    std::shuffle(points.begin(), points.end(), rng);
    points.resize(static_cast<std::size_t>(settings.max_points));
    std::sort(points.begin(), points.end());
  }
  Subset sub;
  const Index m = static_cast<Index>(points.size());
  sub.x.resize(m, d);
  sub.y.resize(m);
  sub.noise_weights.resize(m);
  for (Index k = 0; k < m; ++k) {
    const Index p = points[std::size_t(k)];
    sub.x.row(k) = merged.inputs.row(p);
    sub.y[k] = merged.targets[p];
    sub.noise_weights[k] = 1.0 / merged.counts[p];
    sub.scatter += merged.scatter[p];
    sub.log_count_sum += std::log(merged.counts[p]);
    sub.rows += static_cast<Index>(merged.counts[p]);
  }

  // Data-driven start and box (in log space), relative to the scale s of the targets and to
  // the spread of each input; the noise floor keeps K well conditioned.
  const double scale = detail::target_scale(targets, row_spread(sub), settings);
  VectorXd lengthscale_spreads(d);
  for (Index k = 0; k < d; ++k) {
    double s = standard_deviation(sub.x.col(k));
    // A subset on which an input happens to be constant: the spread of all points stands in.
    if (!(s > kConstantTolerance * sub.x.col(k).cwiseAbs().maxCoeff())) s = spreads[k];
    lengthscale_spreads[k] = s;
  }
  const detail::LogBox box = detail::log_box(lengthscale_spreads, scale, settings);
  const VectorXd& lower = box.lower;
  const VectorXd& upper = box.upper;
  const VectorXd& theta0 = box.start;

  RepeatedRows repeated{sub.noise_weights, sub.scatter, sub.log_count_sum, sub.rows - m};
  MarginalLikelihood ml(sub.x, sub.y, std::move(repeated));
  NegativeLogLikelihood objective(ml);
  LBFGSpp::LBFGSBParam<double> param;
  param.max_iterations = settings.max_iterations;
  param.epsilon = settings.gradient_tolerance * double(sub.x.rows());  // ∇ log p grows with N
  param.epsilon_rel = 0;
  param.past = 1;
  param.delta = 1e-10;
  LBFGSpp::LBFGSBSolver<double> solver(param);

  TrainingResult result;
  result.points_used = m;
  result.duplicates_merged = merged.duplicates();
  result.signal_std_floor = box.signal_floor;
  result.noise_std_floor = box.noise_floor;
  std::normal_distribution<double> normal;
  for (int start_index = 0; start_index <= settings.restarts; ++start_index) {
    VectorXd theta = theta0;
    if (start_index > 0)
      for (Index k = 0; k < theta.size(); ++k) theta[k] += normal(rng);
    theta = theta.cwiseMax(lower).cwiseMin(upper);
    double f = 0;
    try {
      solver.minimize(objective, theta, f, lower, upper);
    } catch (const std::exception&) {
      // The line search gave up (typically at a flat optimum): the best point seen stands.
    }
  }
  if (objective.best_theta.size() == 0)
    throw std::runtime_error("training failed: K was not positive definite at any start");
  result.hyperparameters = from_log(objective.best_theta);
  result.log_marginal_likelihood = -objective.best_value;
  result.evaluations = objective.evaluations;
  return result;
}

}  // namespace gpmpc
