/// \file
/// Soft rows of a stage QP (qp/stage_qp.hpp) as a hard stage QP whose inputs carry the slacks,
/// so that every solver of the hard form solves the exact-penalty problem unchanged.
///
/// A soft row j of stage i (i = 1..Np, Np the terminal) constrains x_i = A_{i−1}x_{i−1} +
/// B_{i−1}u_{i−1} + c_{i−1}. The lifted stage i−1 has the input ũ = (u, σ), σ ∈ R^ns with
/// ns = the largest number of soft rows of a stage, and carries the row as two hard rows
///   D_j A x + D_j B u − σ_t ≤ upper_j − D_j c,     lower_j − D_j c ≤ D_j A x + D_j B u + σ_t,
/// with σ_t ≥ 0 (input bound), ½ρ2_j σ_t² in R̃ and ρ1_j σ_t in r̃. One slack serves both sides:
/// with lower ≤ upper at most one of them is violated. Slack columns of stages with fewer soft
/// rows cost ½σ² and are 0 at the optimum. The slacks do not enter the dynamics (B̃ = [B 0]),
/// so the states are those of the soft problem and R̃ ≻ 0 keeps every Riccati pivot and the
/// condensed Hessian positive definite. Moving the rows one stage back keeps them stage-local
/// (the terminal has no input to carry a slack).
#pragma once

#include <vector>

#include "gpmpc/qp/stage_qp.hpp"

namespace gpmpc::qp {

/// Workspace of the lifting for one soft-row pattern. setup() allocates; update() and
/// recover() do not.
class SoftLifting {
 public:
  /// Records the soft-row pattern of `qp` (validated), sizes and fills the lifted problem.
  /// active() is false, and nothing is lifted, when `qp` has no soft row.
  /// \throws std::invalid_argument from StageQp::validate().
  void setup(const StageQp& qp);

  /// Whether the problem of setup() had soft rows (and lifted() is the problem to solve).
  bool active() const { return active_; }
  /// The lifted hard problem of the last setup/update.
  const StageQp& lifted() const { return lifted_; }
  /// Number of slacks: the soft rows of all stages.
  Index slack_count() const { return slack_count_; }

  /// Refills the lifted problem from `qp` (the vectors, and with Change::all the matrices).
  /// No allocation, no throw. \returns false, leaving lifted() as it was, if `qp` is not valid
  /// or its sizes or soft-row pattern differ from setup().
  bool update(const StageQp& qp, Change what);

  /// From the lifted inputs ũ (Np·(nu + ns), stage-major): the inputs u (Np·nu) and the
  /// slacks (slack_count(): stage 1's soft rows in row order, then stage 2's, …, the
  /// terminal's), clamped at 0 against the solver's tolerance. \returns the largest slack.
  /// No allocation if u and slack have those sizes.
  double recover(const Eigen::Ref<const VectorXd>& lifted_u, VectorXd& u, VectorXd& slack) const;

 private:
  static const Stage& stage(const StageQp& qp, Index i) {
    return qp.stages[static_cast<std::size_t>(i)];
  }

  bool has_pattern_of_setup(const StageQp& qp) const;

  // A, B̃, Q, R̃, S̃ and the D, Ẽ of every lifted row: the data of Change::all.
  void fill_matrices(const StageQp& qp);

  // x₀, c, q, r̃, the bounds and the shifted bounds of the soft rows: the data of Change::vectors.
  void fill_vectors(const StageQp& qp);

  bool active_ = false;
  Index nx_ = 0, nu_ = 0, N_ = 0, ns_ = 0, slack_count_ = 0;
  std::vector<Index> nc_;
  std::vector<std::vector<Index>> hard_, soft_;  ///< per stage 0..Np, the rows of each kind
  StageQp lifted_;
};

}  // namespace gpmpc::qp
