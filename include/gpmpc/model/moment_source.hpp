/// \file
/// MomentSource: a user-supplied evaluator of the learned term's moments, in place of the
/// GpSystem's own MomentEvaluator in every double-precision propagation of that system.
#pragma once

#include <functional>
#include <memory>

#include "gpmpc/fwd.hpp"
#include "gpmpc/moments/moments.hpp"

namespace gpmpc {

/// The moments (μz, Σz, Cov(w̃, z), cross gain G) of the learned term at w̃ ~ N(mean, cov),
/// with the contract of MomentEvaluator::evaluate (docs/conventions.md): `out` comes from
/// MomentEvaluator::make_result() of the system's GP (D = gp_input_dim(), nz =
/// gp_output_dim()), and evaluate() must neither allocate nor throw. What it returns is
/// checked as the propagation checks everything downstream of the moments (a non-success
/// status fails the stage with moments_failed; non-finite or indefinite moments surface as
/// state_not_finite or covariance_not_psd of that stage).
///
/// The typical source decorates a MomentEvaluator of the same model: it evaluates, then
/// inspects, records or alters the result (tests/propagation_test.cpp and
/// examples/common/fault_injection.hpp corrupt it to check what the controllers do).
class MomentSource {
 public:
  virtual ~MomentSource() = default;
  /// Moments by `method` at the GP input w̃ ~ N(mean, cov) (mean: D, cov: D × D) into `out`.
  virtual MomentStatus evaluate(MomentMethod method, const Eigen::Ref<const VectorXd>& mean,
                                const Eigen::Ref<const MatrixXd>& cov, Moments& out) = 0;
};

/// Makes the MomentSource of one propagator from the system's GP and its noise option; called
/// once per propagator at its construction (a source is a mutable workspace: one per
/// propagator, like a MomentEvaluator).
using MomentSourceFactory =
    std::function<std::unique_ptr<MomentSource>(const GpModel& gp, Noise noise)>;

}  // namespace gpmpc
