// Hyperparameter training: log marginal likelihood (4), its analytic gradient, L-BFGS-B.
//
// The O(N³) work (Cholesky factor and inverse of K) goes to LAPACK (OpenBLAS): it is an order
// of magnitude faster than Eigen's portable kernels at N = 2000, which is what keeps training
// on a few thousand points within a minute.
#include "gpmpc/gp/training.hpp"

#include <LBFGSB.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

extern "C" {
void dpotrf_(const char* uplo, const int* n, double* a, const int* lda, int* info);
void dpotri_(const char* uplo, const int* n, double* a, const int* lda, int* info);
}

namespace gpmpc {
namespace {

constexpr double kLog2Pi = 1.8378770664093454835606594728112;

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

/// The marginal likelihood of one data set, with the workspaces that evaluating it needs.
class MarginalLikelihood {
 public:
  MarginalLikelihood(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                     const Eigen::Ref<const VectorXd>& targets)
      : x_(inputs), y_(targets), n_(inputs.rows()), d_(inputs.cols()) {
    scaled_.resize(n_, d_);
    gram_.resize(n_, n_);
    kernel_.resize(n_, n_);
  }

  /// log p(y | θ) and, if `gradient`, ∂/∂θ (log-hyperparameters).
  double evaluate(const SeArdHyperparameters& hyper, VectorXd* gradient) {
    build_kernel(hyper);
    gram_ = kernel_;
    gram_.diagonal().array() += hyper.noise_variance();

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
    const double lml = -0.5 * data_fit - 0.5 * log_det - 0.5 * double(n_) * kLog2Pi;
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
  // ∂K/∂log σg = 2K_se, ∂K/∂log ℓd = K_se ∘ Δd²/ℓd², ∂K/∂log σv = 2σv² I. Lower triangles only:
  // an off-diagonal entry stands for itself and its mirror image.
  VectorXd log_gradient(const SeArdHyperparameters& hyper) {
    VectorXd grad = VectorXd::Zero(d_ + 2);
    double trace_w = 0, sum_wk = 0;
    for (Index j = 0; j < n_; ++j) {
      const double wjj = gram_(j, j) - alpha_[j] * alpha_[j];
      trace_w += wjj;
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
    return grad;
  }

  const Eigen::Ref<const RowMatrixX<double>> x_;
  const Eigen::Ref<const VectorXd> y_;
  const Index n_, d_;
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
  MarginalLikelihood ml(inputs, targets);
  return ml.evaluate(hyper, gradient);
}

TrainingResult train_hyperparameters(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                     const Eigen::Ref<const VectorXd>& targets,
                                     const TrainingOptions& options) {
  check_data(inputs, targets);
  if (options.max_points < 2) throw std::invalid_argument("max_points must be >= 2");
  if (options.max_iterations < 1) throw std::invalid_argument("max_iterations must be >= 1");
  if (options.restarts < 0) throw std::invalid_argument("restarts must be >= 0");
  if (!(options.min_noise_ratio > 0)) throw std::invalid_argument("min_noise_ratio must be > 0");

  std::mt19937_64 rng(options.seed);
  const Index n_all = inputs.rows(), d = inputs.cols();

  // Subset of data: a seeded random choice of max_points rows, kept in their original order.
  RowMatrixX<double> x;
  VectorXd y;
  if (n_all > options.max_points) {
    std::vector<Index> rows(static_cast<std::size_t>(n_all));
    std::iota(rows.begin(), rows.end(), Index(0));
    std::shuffle(rows.begin(), rows.end(), rng);
    rows.resize(static_cast<std::size_t>(options.max_points));
    std::sort(rows.begin(), rows.end());
    x.resize(options.max_points, d);
    y.resize(options.max_points);
    for (Index k = 0; k < options.max_points; ++k) {
      x.row(k) = inputs.row(rows[std::size_t(k)]);
      y[k] = targets[rows[std::size_t(k)]];
    }
  } else {
    x = inputs;
    y = targets;
  }

  // Data-driven start and box (in log space); the noise floor keeps K well conditioned.
  const double y_std = std::max(standard_deviation(y), 1e-12 * (1.0 + y.cwiseAbs().maxCoeff()));
  SeArdHyperparameters start{y_std, VectorXd(d), 0.1 * y_std};
  VectorXd lower(d + 2), upper(d + 2);
  for (Index k = 0; k < d; ++k) {
    double s = standard_deviation(x.col(k));
    if (!(s > 0)) s = 1.0;  // a constant input: any lengthscale explains it
    start.lengthscales[k] = s;
    lower[1 + k] = std::log(1e-3 * s);
    upper[1 + k] = std::log(1e3 * s);
  }
  lower[0] = std::log(1e-3 * y_std);
  upper[0] = std::log(1e3 * y_std);
  lower[d + 1] = std::log(options.min_noise_ratio * y_std);
  upper[d + 1] = std::log(10.0 * y_std);
  const VectorXd theta0 = to_log(start).cwiseMax(lower).cwiseMin(upper);

  MarginalLikelihood ml(x, y);
  NegativeLogLikelihood objective(ml);
  LBFGSpp::LBFGSBParam<double> param;
  param.max_iterations = options.max_iterations;
  param.epsilon = options.gradient_tolerance * double(x.rows());  // ∇ log p grows with N
  param.epsilon_rel = 0;
  param.past = 1;
  param.delta = 1e-10;
  LBFGSpp::LBFGSBSolver<double> solver(param);

  TrainingResult result;
  result.points_used = x.rows();
  std::normal_distribution<double> normal;
  for (int start_index = 0; start_index <= options.restarts; ++start_index) {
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
