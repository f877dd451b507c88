/// \file
/// Dense dual active-set QP solver (Goldfarb–Idnani, in the DAQP form of Arnström, Bemporad
/// and Axehill 2022: the active set is factorised as LDLᵀ of its Gram matrix in the H⁻¹ metric,
/// updated row by row when a constraint enters or leaves).
///
/// Problem (dense::Qp): min ½xᵀHx + fᵀx s.t. lower ≤ A x ≤ upper, lb ≤ x ≤ ub, H ≻ 0 (an H
/// that is not positive definite is reported as Status::not_convex, never thrown).
///
/// Why this form: with the Gram matrix G = Ā H⁻¹ Āᵀ of all n + m constraints (Ā = [I; A])
/// precomputed once per (H, A), an iteration costs O(q·(n + m) + q²) for q active constraints
/// instead of the O(n²) of a factor-of-H update, and a change of f or of the bounds costs one
/// solve with the Cholesky factor of H. The price is (n + m)² doubles of memory, which suits
/// condensed MPC problems (n = Np·nu of a few hundred).
///
/// Algorithm, with signed constraints ãₖ = sₖ āₖ (sₖ = +1 upper, −1 lower) and λ ≥ 0:
///   x(λ) = x_u − H⁻¹ Σ ãₖ λₖ,  x_u = −H⁻¹ f.  Start from λ = 0 on a (warm) active set W.
///   repeat: solve G̃_W λ* = d̃_W (the active constraints hold with equality);
///     if λ* ≥ 0: λ = λ*; add the most violated constraint (none: optimal);
///     else: step λ toward λ* until a multiplier hits 0, drop that constraint.
///   Adding a constraint linearly dependent on W (zero pivot) moves λ along the null-space
///   direction p (G̃ p = 0, x unchanged) until an active multiplier hits 0 and drops it; if no
///   multiplier blocks, the dual is unbounded and the primal is infeasible.
///   An equality (lower = upper: an equality row, a fixed variable) keeps a multiplier of either
///   sign once active and is never dropped, so a warm start with it at the "wrong" side costs
///   nothing.
#pragma once

#include <Eigen/Cholesky>

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/dense/model.hpp"
#include "gpmpc/qp/dense/results.hpp"
#include "gpmpc/qp/detail/dual_active_set.hpp"
#include "gpmpc/qp/detail/dual_solver_base.hpp"

namespace gpmpc::qp::dense {

/// Dense dual active-set solver. setup() allocates and factorises; update() and solve()
/// neither allocate nor throw (after setup): data they cannot
/// take come back as the status of the next solve (invalid_data, not_convex).
///
/// Constraint indices inside the solver: k ∈ [0, n) is the bound on x_k, k ∈ [n, n + m) the
/// general row k − n.
class Solver : private detail::DualSolverBase<Result> {
 public:
  Solver() = default;
  /// Same as setup(qp, settings).
  explicit Solver(const Qp& qp, const Settings& settings = {}) { setup(qp, settings); }

  /// Validates the problem, factorises H (Cholesky), builds the Gram matrix of all constraints
  /// and sizes every workspace for n variables, m rows. An H that is not positive definite
  /// is not an error here: solve() returns not_convex until an update brings one that is.
  /// \throws std::invalid_argument for bad sizes, NaN or an asymmetric H.
  void setup(const Qp& qp, const Settings& settings = {});

  /// Takes new data of the sizes given to setup(). Neither allocates nor throws; the
  /// warm-start active set of the last solve stays usable. Like sparse::Solver::update(), the
  /// solver keeps its own copy of what it takes (the caller's qp may change afterwards).
  ///  - Change::vectors: f, lower, upper, lb, ub and constant; H and A must be those last
  ///    taken (not checked: that would cost as much as the update). One Cholesky solve and
  ///    one product with A.
  ///  - Change::all: also H and A, refactorised in the storage of setup() (for A(p) and B(p)
  ///    that change every LPV iteration).
  /// Data of other sizes, with a NaN or an asymmetric H are not taken: the solves return
  /// invalid_data until an update is taken (a Change::all one if the refused update was
  /// Change::all, whose vectors were meant for the refused matrices). An H that is not
  /// positive definite is taken (the solves return not_convex).
  /// \throws std::logic_error before setup().
  void update(const Qp& qp, Change what);

  /// Cold solve from the empty active set. Does not allocate.
  Status solve();

  /// Warm solve starting from `warm` (e.g. the previous result's active set): its entries
  /// whose bound is finite and that are linearly independent of the earlier ones are
  /// factorised first; wrong guesses are dropped by the iterations. A dual method needs no
  /// primal starting point. Does not allocate. An active set whose sizes are not n and m
  /// gives invalid_data.
  Status solve(const ActiveSet& warm);

  /// Result of the last solve.
  const Result& result() const { return result_; }
  /// The settings of setup() or set_settings().
  const Settings& settings() const { return settings_; }
  /// Changes the settings without a new setup.
  void set_settings(const Settings& s) { settings_ = s; }
  Index n() const { return n_; }  ///< Number of variables of setup().
  Index m() const { return m_; }  ///< Number of general rows of setup().

 private:
  // update(qp, Change::all).
  void update_matrices(const Qp& qp);

  // update(qp, Change::vectors), also the last part of setup() and of update_matrices().
  void update_vectors(const Qp& qp);

  friend class detail::DualActiveSet;  // calls the backend functions below

  // Backend of the dual iteration (qp/detail/dual_active_set.hpp): Gram entries are read from
  // the precomputed G.
  void gram_column(Index k, VectorXd& col, double& gkk) const;
  double gram(Index t, Index c) const { return G_(das_.active(t), das_.active(c)); }
  void appended(Index, const VectorXd&, double) const {}
  void removed(Index, Index) const {}

  /// Cholesky factor of H_ and the Gram matrix G = Ā H⁻¹ Āᵀ of A_, in storage sized by setup().
  /// False (G not built) if H_ is not positive definite within settings_.definite_tolerance.
  bool factorize();

  /// Declares to the dual iteration every variable whose H row is zero off the diagonal and
  /// that at most two rows of A use (Settings::implicit_decoupled_bounds). O(n(n + m)).
  void declare_decoupled();

  /// v = Ā x(λ) for the current λ, O(q·(n + m)): a combination of Gram columns.
  void constraint_values(VectorXd& v) const;

  /// x = −H⁻¹(f + Āᵀy) for the current λ, y the signed multipliers.
  void primal();

  /// aₖᵀx at the result's x.
  double constraint_value(Index k) const;

  friend class detail::DualSolverBase<Result>;  // calls finish()

  /// The rest of the result after the iteration: x recomputed from the Cholesky factor (more
  /// accurate than accumulating Gram columns), refined on the active equalities, and the
  /// objective.
  void finish();

  Index n_ = 0, m_ = 0;
  MatrixXd H_, A_;
  Eigen::LLT<MatrixXd> llt_;
  MatrixXd G_;  ///< (n+m)², Gram matrix Ā H⁻¹ Āᵀ.
  MatrixXd W_;  ///< n × (n+m), L⁻¹ Āᵀ (workspace of factorize()).
  VectorXd f_;  ///< n
  double constant_ = 0.0;
  VectorXd xu_;   ///< n, unconstrained minimiser −H⁻¹ f.
  VectorXd rhs_;  ///< n, f + Āᵀy of the last primal().
};

}  // namespace gpmpc::qp::dense
