/// \file
/// The posterior of each GP output at the mean μw for a first-order AD scalar, evaluated in
/// double with its derivatives in w and chained into the scalar's derivatives: mean
/// equivalence and the Taylor moments (eq. (9)) of MomentEvaluatorTpl for such scalars.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/fwd.hpp"
#include "gpmpc/gp/gp_model.hpp"

namespace gpmpc::detail {

/// μ, ∇μ and σ² (without noise) of output i at a point w whose entries are first-order AD
/// scalars. The posterior is not run on AD scalars: it is evaluated in double at the value of
/// w together with its derivatives in w — ∇μ, ∇²μ (J = ∇μᵀ enters Σz and G) and ∇σ² — and
/// chained into the scalar's derivatives,
///   μ̇ = ∇μᵀ ẇ,   J̇ = ∇²μ ẇ,   (σ²)˙ = ∇σ²ᵀ ẇ,
/// the same first derivatives for O(N² + ND²) double operations per output instead of O(N²)
/// operations on AD scalars (each carrying every derivative). The model's data are taken as
/// constants (their values); the workspace is sized at construction.
template <typename Scalar>
class ChainedPosteriorTpl {
 public:
  using Vector = VectorX<Scalar>;

  /// Copies the values of `model`'s data (the model need not outlive this object) into
  /// storage sized for its capacities.
  explicit ChainedPosteriorTpl(const GpModelTpl<Scalar>& model) : dim_(model.input_dim()) {
    for (Index i = 0; i < model.output_dim(); ++i) outputs_.emplace_back();
    expansion_.gradient.setZero(dim_);
    expansion_.variance_gradient.setZero(dim_);
    expansion_.hessian.setZero(dim_, dim_);
    point_.setZero(dim_);
    size_workspace(model.max_capacity());
    refresh(model);
  }

  /// Copies the values of `model`'s data again (the constructor's model, rewritten in place).
  /// Does not allocate while each dictionary fits the capacity the storage was sized for.
  void refresh(const GpModelTpl<Scalar>& model) {
    auto value = [](const Scalar& x) { return value_of(x); };
    for (Index i = 0; i < model.output_dim(); ++i) {
      const auto& o = model.output(i);
      const auto& ell = o.hyperparameters().lengthscales;
      OutputValues& v = outputs_[static_cast<std::size_t>(i)];
      const Index n = o.size();
      if (v.inputs.rows() < n || v.inv_lambda.size() != dim_) {
        v.inputs.setZero(o.capacity(), dim_);
        v.cholesky_lower.setZero(o.capacity(), o.capacity());
        v.inducing_factor.setZero(o.sparse() ? o.capacity() : 0, o.sparse() ? o.capacity() : 0);
        v.beta.setZero(o.capacity());
        v.inv_lambda.setZero(dim_);
      }
      v.size = n;
      v.inputs.topRows(n) = o.inputs().unaryExpr(value);
      v.cholesky_lower.topLeftCorner(n, n) = o.cholesky_lower().unaryExpr(value);
      v.beta.head(n) = o.beta().unaryExpr(value);
      v.sparse = o.sparse();
      if (v.sparse) v.inducing_factor.topLeftCorner(n, n) = o.inducing_factor().unaryExpr(value);
      for (Index d = 0; d < dim_; ++d) v.inv_lambda[d] = value_of(Scalar(1) / (ell[d] * ell[d]));
      v.signal_variance = value_of(o.hyperparameters().signal_variance());
      v.prior_mean = value_of(o.prior_mean());
      v.output_scale = value_of(o.output_scale());
      v.scaled = !(v.prior_mean == 0 && v.output_scale == 1);
    }
    if (kernel_.size() < model.max_dictionary_size()) size_workspace(model.max_capacity());
  }

  /// μ and σ² of output i at w.
  void mean_and_variance(Index i, const Eigen::Ref<const Vector>& w, Scalar& mean,
                         Scalar& variance) {
    expand(i, w, /*with_hessian=*/false);
    mean = chained(expansion_.mean, expansion_.gradient, w);
    variance = chained(expansion_.variance, expansion_.variance_gradient, w);
  }

  /// μ, ∇μ (into `gradient`, size D) and σ² of output i at w.
  void mean_gradient_and_variance(Index i, const Eigen::Ref<const Vector>& w, Scalar& mean,
                                  Eigen::Ref<Vector> gradient, Scalar& variance) {
    expand(i, w, /*with_hessian=*/true);
    mean = chained(expansion_.mean, expansion_.gradient, w);
    for (Index d = 0; d < dim_; ++d)
      gradient[d] = chained(expansion_.gradient[d], expansion_.hessian.row(d), w);
    variance = chained(expansion_.variance, expansion_.variance_gradient, w);
  }

 private:
  // The values of one output's data: the dictionary (N × D, one point per row), the Cholesky
  // factor of K, β (each in the leading part of storage sized for the capacity), Λ⁻¹, σg², m
  // and s, and whether (m, s) ≠ (0, 1).
  struct OutputValues {
    Index size = 0;  // N
    MatrixXd inputs, cholesky_lower;
    MatrixXd inducing_factor;  // R of a sparse output (GpOutputTpl::inducing_factor())
    VectorXd beta, inv_lambda;
    double signal_variance = 0, prior_mean = 0, output_scale = 1;
    bool scaled = false, sparse = false;
  };
  // The posterior of one output at a point with its derivatives in the point.
  struct Expansion {
    double mean = 0, variance = 0;
    VectorXd gradient, variance_gradient;  // ∇μ, ∇σ² (D)
    MatrixXd hessian;                      // ∇²μ (D × D)
  };

  // The posterior of output i at the value of w, in double: with aτ = Λ⁻¹(xτ − w),
  // kτ = σg² exp(−½ (xτ − w)ᵀΛ⁻¹(xτ − w)) and cτ = βτkτ,
  //   μ = Σ cτ,  ∇μ = Σ cτ aτ,  ∇²μ = Σ cτ aτaτᵀ − (Σ cτ) Λ⁻¹,
  //   σ² = σg² − ‖L⁻¹k‖²,  ∇σ² = −2 Σ (K⁻¹k)τ kτ aτ   (K = LLᵀ),
  // for a sparse output σ² = σg² − ‖v‖² + ‖Rv‖² and Qk = L⁻ᵀ(v − RᵀRv) in place of K⁻¹k,
  // v = L⁻¹k,
  // of the normalised gi, then mapped onto zi = m + s·gi. A variance clamped at 0 against
  // rounding has no gradient.
  void expand(Index i, const Eigen::Ref<const Vector>& w, bool with_hessian) {
    const OutputValues& o = outputs_[static_cast<std::size_t>(i)];
    const Index n = o.size;
    Expansion& e = expansion_;
    for (Index d = 0; d < dim_; ++d) point_[d] = value_of(w[d]);
    auto a = scaled_offsets_.topRows(n);
    auto k = kernel_.head(n);
    for (Index d = 0; d < dim_; ++d)
      a.col(d) = (o.inputs.col(d).head(n).array() - point_[d]) * o.inv_lambda[d];
    for (Index t = 0; t < n; ++t) {
      double sq = 0;
      for (Index d = 0; d < dim_; ++d) sq += a(t, d) * (o.inputs(t, d) - point_[d]);
      k[t] = o.signal_variance * std::exp(-0.5 * sq);
    }
    auto c = mean_weights_.head(n);
    c = o.beta.head(n).cwiseProduct(k);
    e.mean = c.sum();
    e.gradient.noalias() = a.transpose() * c;
    if (with_hessian) {
      auto ca = weighted_offsets_.topRows(n);
      ca = c.asDiagonal() * a;
      e.hessian.noalias() = a.transpose() * ca;
      e.hessian.diagonal() -= e.mean * o.inv_lambda;
    }
    auto v = variance_weights_.head(n);
    v = k;
    const auto chol = o.cholesky_lower.topLeftCorner(n, n);
    chol.template triangularView<Eigen::Lower>().solveInPlace(v);  // L⁻¹k
    e.variance = o.signal_variance - v.squaredNorm();
    if (o.sparse) {
      const auto r = o.inducing_factor.topLeftCorner(n, n);
      auto rv = inducing_weights_.head(n);
      rv.noalias() = r.template triangularView<Eigen::Upper>() * v;
      e.variance += rv.squaredNorm();
      v.noalias() -= r.transpose().template triangularView<Eigen::Lower>() * rv;  // v − RᵀRv
    }
    if (e.variance <= 0) {
      e.variance = 0;
      e.variance_gradient.setZero();
    } else {
      chol.template triangularView<Eigen::Lower>().transpose().solveInPlace(v);  // K⁻¹k (Qk)
      v.array() *= k.array();
      e.variance_gradient.noalias() = -2.0 * (a.transpose() * v);
    }
    if (o.scaled) {
      const double s = o.output_scale;
      e.mean = o.prior_mean + s * e.mean;
      e.gradient *= s;
      if (with_hessian) e.hessian *= s;
      e.variance *= s * s;
      e.variance_gradient *= s * s;
    }
  }

  // The workspace of expand() for dictionaries of up to n_max points.
  void size_workspace(Index n_max) {
    scaled_offsets_.setZero(n_max, dim_);
    weighted_offsets_.setZero(n_max, dim_);
    kernel_.setZero(n_max);
    mean_weights_.setZero(n_max);
    variance_weights_.setZero(n_max);
    inducing_weights_.setZero(n_max);
  }

  // The AD scalar with value `value` and derivatives Σd gradient[d] · (derivatives of w[d]).
  // Entries of w without derivatives (constants) contribute nothing; if none has any, the
  // result is a constant too.
  template <typename Gradient>
  static Scalar chained(double value, const Gradient& gradient, const Eigen::Ref<const Vector>& w) {
    Index ns = 0;
    for (Index d = 0; d < w.size(); ++d) ns = std::max(ns, Index(w[d].derivatives().size()));
    Scalar out(value);
    if (ns == 0) return out;
    out.derivatives().setZero(ns);
    for (Index d = 0; d < w.size(); ++d)
      if (w[d].derivatives().size() == ns && gradient[d] != 0)
        out.derivatives() += gradient[d] * w[d].derivatives();
    return out;
  }

  Index dim_;
  std::vector<OutputValues> outputs_;
  Expansion expansion_;
  MatrixXd scaled_offsets_;    // aτ = Λ⁻¹(xτ − w), max N × D
  MatrixXd weighted_offsets_;  // cτaτ, max N × D
  VectorXd kernel_;            // kτ, max N
  VectorXd mean_weights_;      // cτ = βτkτ, max N
  VectorXd variance_weights_;  // L⁻¹k, then (K⁻¹k)τ kτ, max N
  VectorXd inducing_weights_;  // Rv of a sparse output, max M
  VectorXd point_;             // the value of w, D
};

}  // namespace gpmpc::detail
