/// \file
/// Learning in the loop: measured transitions (x(k), u(k), x(k+1)) become training samples
/// through the ResidualMap of offline fitting, enter budgeted online GP outputs, and are
/// written into the GpModel the controllers propagate, in place (docs/online.md).
#pragma once

#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "gpmpc/gp/online.hpp"
#include "gpmpc/model/gp_system.hpp"
#include "gpmpc/model/residual_data.hpp"

namespace gpmpc {

/// Turns each measured transition of the plant into one training sample per GP output of a
/// GpSystem and keeps the system's model up to date with what was learned:
///   (w̃, z) = ResidualMap::sample(x, u, x⁺),  w̃ = S·(x, u), z = Bd⁺ (x⁺ − f(x, u)),
/// the map residual_training_data() uses offline, so that online and offline samples agree.
/// Output i is offered (w̃, zi) under its own BudgetedGpOutput (admission, outlier rejection,
/// eviction); every output that admitted its sample is copied into the model in place
/// (OnlineGpOutput::copy_to), which advances the model's revision: every LpvMpc,
/// NmpcController, Propagator or MomentEvaluator of the model uses the updated posterior from
/// its next evaluation on (the next control step).
///
/// learn() costs O(m² + mD) per output, never allocates and never throws. Not thread-safe:
/// call it between control steps, on the thread that steps the controllers.
class TransitionLearner {
 public:
  /// \param model    the GP the system propagates (the object behind system.gp()); the
  ///                 learner starts from its outputs and writes them. Must outlive the learner.
  /// \param system   a system with a GP (f, Bd and S give the residual map).
  /// \param settings the budget and the admission thresholds of every output.
  /// Reserves `model` for settings.budget points per output (GpModel::reserve): build the
  /// learner before the controllers and propagators of the system, whose buffers are sized for
  /// the capacity they see, or reserve the model yourself first.
  /// \throws std::invalid_argument if `model` is not the system's GP, or as ResidualMap and
  ///         BudgetedGpOutput do (a Bd that is not injective, a budget below an output's
  ///         dictionary).
  TransitionLearner(GpModel& model, const GpSystem& system, const BudgetSettings& settings)
      : model_(&checked(model, system)), map_(system) {
    model.reserve(settings.budget);
    outputs_.reserve(static_cast<std::size_t>(model.output_dim()));
    for (Index i = 0; i < model.output_dim(); ++i) {
      try {
        outputs_.emplace_back(model.output(i), settings);
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument("output " + std::to_string(i) + ": " + e.what());
      }
    }
    statuses_.assign(outputs_.size(), SampleStatus::not_informative);
    gp_input_.setZero(map_.gp_input_dim());
    target_.setZero(map_.gp_output_dim());
  }

  /// Learns from the transition x(k), u(k) → x(k+1). A transition the map refuses (a NaN or
  /// Inf, a wrong size, f(x, u) not finite) is offered as a non-finite sample, so every output
  /// rejects and counts it (not_finite) and nothing learned is lost.
  /// \returns the status of each output's offer (nz entries), valid until the next call.
  const std::vector<SampleStatus>& learn(const Eigen::Ref<const VectorXd>& state,
                                         const Eigen::Ref<const VectorXd>& input,
                                         const Eigen::Ref<const VectorXd>& next_state) {
    if (!map_.sample(state, input, next_state, gp_input_, target_))
      target_.setConstant(std::numeric_limits<double>::quiet_NaN());
    for (std::size_t i = 0; i < outputs_.size(); ++i) {
      statuses_[i] = outputs_[i].offer(gp_input_, target_[static_cast<Index>(i)]);
      if (statuses_[i] == SampleStatus::admitted)
        outputs_[i].output().copy_to(*model_, static_cast<Index>(i));
    }
    return statuses_;
  }

  /// Output i's learner (its dictionary, counters and settings).
  const BudgetedGpOutput& output(Index i) const { return outputs_[static_cast<std::size_t>(i)]; }
  Index output_dim() const { return static_cast<Index>(outputs_.size()); }  ///< nz.
  /// The map from transitions to samples (that of offline fitting, for the same system).
  const ResidualMap& residual_map() const { return map_; }
  /// The sample of the last learn(): w̃ (D) and z (nz; NaN if the map refused the transition).
  const VectorXd& last_gp_input() const { return gp_input_; }
  const VectorXd& last_target() const { return target_; }  ///< See last_gp_input().

 private:
  static GpModel& checked(GpModel& model, const GpSystem& system) {
    if (!system.has_gp() || &system.gp() != &model)
      throw std::invalid_argument(
          "TransitionLearner: the model must be the system's GP (the object behind "
          "system.gp()), so that what is learned reaches the system's controllers");
    return model;
  }

  GpModel* model_;
  ResidualMap map_;
  std::vector<BudgetedGpOutput> outputs_;
  std::vector<SampleStatus> statuses_;
  VectorXd gp_input_, target_;
};

}  // namespace gpmpc
