/// \file
/// The line search of iterated LPV-MPC on the input update of a QP.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

namespace gpmpc {

/// Backtracking on the input update of Algorithm 1: the trial plans base + α (target − base),
/// α = 1, ½, ¼, … (the first is the QP's plan itself), and the rule that accepts one. A trial
/// is accepted when its merit is below the current one, or, for the full step only, when the
/// iteration contracts: its scheduling change is below εp or below the previous full step's
/// change. The fixed point of (23)–(27) freezes Σx and the GP term of c(p), so it is not the
/// merit's minimiser and near it the merit may rise by that gap. Does not allocate after
/// construction.
class LineSearch {
 public:
  /// \param trials    step lengths tried (LpvSettings::line_search_trials); 0: one trial, the
  ///                  full step, always accepted (the paper's Algorithm 1).
  /// \param tolerance εp of (29) (LpvSettings::scheduling_tolerance).
  /// \param base_like a plan (nu × Np) that sizes the workspace.
  LineSearch(int trials, double tolerance, const Eigen::MatrixXd& base_like)
      : trials_(trials), tolerance_(tolerance), base_(base_like) {}

  /// The number of trials: max(1, trials).
  int trials() const { return std::max(1, trials_); }
  /// α of trial k: 2⁻ᵏ.
  static double step_length(int k) { return std::ldexp(1.0, -k); }

  /// Starts a search from `base` (the plan the QP was built on), kept until the next start.
  void start(const Eigen::MatrixXd& base) { base_ = base; }
  /// The plan the search started from.
  const Eigen::MatrixXd& base() const { return base_; }
  /// Writes trial k's plan into `plan`: the target (the QP's plan) for k = 0, else
  /// base + α (target − base).
  void trial_plan(int k, const Eigen::MatrixXd& target, Eigen::MatrixXd& plan) const {
    if (k == 0)
      plan = target;
    else
      plan = base_ + step_length(k) * (target - base_);
  }

  /// Whether trial k, whose simulation has this merit and scheduling change (29), is
  /// accepted from a plan of merit `current_merit`; `previous_change` is the change a full
  /// step must stay below to count as contracting (−1: none does).
  bool accepts(int k, double merit, double change, double current_merit,
               double previous_change) const {
    return trials_ == 0 || merit < current_merit ||
           (k == 0 && (change < tolerance_ || change < previous_change));
  }

 private:
  int trials_;
  double tolerance_;
  Eigen::MatrixXd base_;
};

}  // namespace gpmpc
