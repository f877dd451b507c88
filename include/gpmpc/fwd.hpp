/// \file
/// Forward declarations and the Eigen shorthands used throughout gpmpc.
#pragma once

#include <Eigen/Core>

namespace gpmpc {

/// Sizes and indices, Eigen's signed index type (std::ptrdiff_t).
using Index = Eigen::Index;

/// Dynamic column vector of a scalar type: double, or an automatic-differentiation scalar.
template <typename Scalar>
using VectorX = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
/// Dynamic column-major matrix of a scalar type.
template <typename Scalar>
using MatrixX = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
/// Row-major dynamic matrix: one training point per row keeps each point contiguous.
template <typename Scalar>
using RowMatrixX = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

using VectorXd = VectorX<double>;  ///< Dynamic vector of doubles.
using MatrixXd = MatrixX<double>;  ///< Dynamic column-major matrix of doubles.

/// Whether the measurement/process noise variance σv² of a GP output is part of a predicted
/// variance. `exclude` gives the variance of the latent function g (eq. (5) without σv², (10b));
/// `include` adds σv,i² to the i-th diagonal entry. The noise is independent of the input, so
/// it never changes a mean or an input–output covariance.
enum class Noise { exclude, include };

template <typename Scalar>
struct SeArdHyperparametersTpl;
template <typename Scalar>
struct OutputScalingTpl;
template <typename Scalar>
class GpOutputTpl;
template <typename Scalar>
struct InducingPosteriorTpl;
template <typename Scalar>
class GpModelTpl;
template <typename Scalar>
struct MomentsTpl;
template <typename Scalar>
class MomentEvaluatorTpl;

// The double instantiations, which the API uses; the templates also take AD scalars.
using SeArdHyperparameters = SeArdHyperparametersTpl<double>;  ///< Kernel hyperparameters.
using OutputScaling = OutputScalingTpl<double>;                ///< Target offset and scale.
using GpOutput = GpOutputTpl<double>;                          ///< One GP output.
using InducingPosterior = InducingPosteriorTpl<double>;        ///< A sparse output's u ~ N(m, S).
using GpModel = GpModelTpl<double>;                            ///< A multi-output GP.
using Moments = MomentsTpl<double>;                            ///< Moments of z = g(w).
using MomentEvaluator = MomentEvaluatorTpl<double>;            ///< Computes Moments.
}  // namespace gpmpc
