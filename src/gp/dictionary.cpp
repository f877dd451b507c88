// Sparse dictionary by greedy maximum posterior variance (paper §5.1.3).
//
// Greedy selection by largest posterior variance is a pivoted Cholesky factorisation of the
// noisy Gram matrix K̃ = K_se + σv²I, stopped early: after choosing S, the residual diagonal
// of K̃ at a point x ∉ S is σg² + σv² − kₛ(x)ᵀ(Kₛ + σv²I)⁻¹kₛ(x), i.e. its latent posterior
// variance plus σv². Each step costs one kernel column and one rank-1 update.
#include "gpmpc/gp/dictionary.hpp"

#include <stdexcept>
#include <string>

#include "gpmpc/gp/gp_output.hpp"

namespace gpmpc {

std::vector<Index> select_dictionary(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                     const SeArdHyperparameters& hyper,
                                     const DictionarySettings& settings) {
  hyper.validate();
  if (inputs.cols() != hyper.input_dim())
    throw std::invalid_argument("inputs have " + std::to_string(inputs.cols()) +
                                " columns but lengthscales has " +
                                std::to_string(hyper.input_dim()) + " entries");
  if (!inputs.allFinite()) throw std::invalid_argument("inputs contain NaN or Inf");
  if (settings.max_size < 0) throw std::invalid_argument("max_size must be >= 0");
  if (!(settings.variance_threshold >= 0))
    throw std::invalid_argument("variance_threshold must be >= 0");

  const Index n = inputs.rows();
  const Index capacity = std::min(n, settings.max_size);
  const double noise_var = hyper.noise_variance();
  const double stop_below = settings.variance_threshold * hyper.signal_variance();

  MatrixXd factor(n, capacity);  // columns of the partial Cholesky factor G
  VectorXd residual = VectorXd::Constant(n, hyper.signal_variance() + noise_var);
  std::vector<bool> chosen(static_cast<std::size_t>(n), false);
  std::vector<Index> order;
  order.reserve(static_cast<std::size_t>(capacity));

  for (Index m = 0; m < capacity; ++m) {
    Index pivot = -1;
    double largest = -1;
    for (Index i = 0; i < n; ++i)
      if (!chosen[std::size_t(i)] && residual[i] > largest) {
        largest = residual[i];
        pivot = i;
      }
    if (pivot < 0 || largest - noise_var <= stop_below) break;
    chosen[std::size_t(pivot)] = true;
    order.push_back(pivot);

    auto column = factor.col(m);
    for (Index i = 0; i < n; ++i)
      column[i] = i == pivot ? hyper.signal_variance() + noise_var
                             : se_ard_kernel(hyper, inputs.row(i), inputs.row(pivot));
    column.noalias() -= factor.leftCols(m) * factor.row(pivot).head(m).transpose();
    column /= std::sqrt(largest);
    residual -= column.cwiseAbs2();
  }
  return order;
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
