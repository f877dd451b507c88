/// \file
/// Forward declarations and the Eigen shorthands used throughout gpmpc.
#pragma once

#include <Eigen/Core>

namespace gpmpc {

using Index = Eigen::Index;

template <typename Scalar>
using VectorX = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
template <typename Scalar>
using MatrixX = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
/// Row-major dynamic matrix: one training point per row keeps each point contiguous.
template <typename Scalar>
using RowMatrixX = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

using VectorXd = VectorX<double>;
using MatrixXd = MatrixX<double>;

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
class GpModelTpl;
template <typename Scalar>
struct MomentsTpl;
template <typename Scalar>
class MomentEvaluatorTpl;

using SeArdHyperparameters = SeArdHyperparametersTpl<double>;
using OutputScaling = OutputScalingTpl<double>;
using GpOutput = GpOutputTpl<double>;
using GpModel = GpModelTpl<double>;
using Moments = MomentsTpl<double>;
using MomentEvaluator = MomentEvaluatorTpl<double>;

}  // namespace gpmpc
