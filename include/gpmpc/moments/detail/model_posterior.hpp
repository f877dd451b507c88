/// \file
/// The posterior of each GP output at the mean μw, from the model's own evaluation: mean
/// equivalence and the Taylor moments (eq. (9)) of MomentEvaluatorTpl for double and for
/// nested AD scalars.
#pragma once

#include "gpmpc/fwd.hpp"
#include "gpmpc/gp/gp_model.hpp"

namespace gpmpc::detail {

/// μ, ∇μ and σ² (without noise) of output i at a point w, by GpOutputTpl's own functions, in a
/// variance workspace sized at construction (no allocation for Scalar = double).
template <typename Scalar>
class ModelPosteriorTpl {
 public:
  using Vector = VectorX<Scalar>;

  /// Keeps a reference to `model` (it must outlive this object).
  explicit ModelPosteriorTpl(const GpModelTpl<Scalar>& model)
      : model_(&model), variance_work_(Vector::Zero(model.max_capacity())) {}

  /// Follows the model (rewritten in place): only the workspace's size depends on it.
  void refresh(const GpModelTpl<Scalar>& model) {
    if (variance_work_.size() < model.max_dictionary_size())
      variance_work_.setZero(model.max_capacity());
  }

  /// μ and σ² of output i at w.
  void mean_and_variance(Index i, const Eigen::Ref<const Vector>& w, Scalar& mean,
                         Scalar& variance) {
    const auto& o = model_->output(i);
    mean = o.mean(w);
    variance = o.variance(w, Noise::exclude, variance_work_.head(o.size()));
  }

  /// μ, ∇μ (into `gradient`, size D) and σ² of output i at w.
  void mean_gradient_and_variance(Index i, const Eigen::Ref<const Vector>& w, Scalar& mean,
                                  Eigen::Ref<Vector> gradient, Scalar& variance) {
    const auto& o = model_->output(i);
    mean = o.mean_and_gradient(w, gradient);
    variance = o.variance(w, Noise::exclude, variance_work_.head(o.size()));
  }

 private:
  const GpModelTpl<Scalar>* model_;
  Vector variance_work_;  // L⁻¹k(w), max N
};

}  // namespace gpmpc::detail
