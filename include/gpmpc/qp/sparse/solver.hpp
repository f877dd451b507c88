/// \file
/// Sparse dual active-set QP solver on the stage-structured form (qp/stage_qp.hpp): the dense
/// solver's Goldfarb–Idnani/DAQP iteration (qp/dense/solver.hpp) with every product with H⁻¹
/// replaced by a Riccati recursion on the stages, so nothing horizon-squared is ever formed.
///
/// With z = (u₀, x₁, u₁, …, x_N) and the dynamics as equalities, let P be the operator that maps
/// a cost gradient g to the minimiser −P g of ½zᵀHz + gᵀz s.t. homogeneous dynamics: it is the
/// condensed H⁻¹ in stage coordinates. The dual iteration needs
///  - z_u, the minimiser without inequality constraints: one Riccati solve per update();
///  - Gram entries aⱼᵀP aₖ between active constraints: when k enters, one Riccati solve with
///    the gradient −aₖ (nonzero at one stage only) gives P aₖ, and its values at the q active
///    constraints give the new column: O(Np·nx·(nx + nu) + q);
///  - the constraint values at z(λ) (to find the most violated one): one Riccati solve with
///    g = (q, r) + Σ yₖaₖ, O(Np·nx·(nx + nu) + m).
/// The Riccati factorisation (P_i, K_i and the Cholesky factor of R̄_i = R + BᵀP_{i+1}B) costs
/// O(Np·(nx + nu)³) and depends on (A, B, Q, R, S) only: update(Change::vectors) does not
/// refactorise. An iteration is linear in Np (plus O(q²) for the LDLᵀ of the active Gram
/// matrix), against O(q·(n + m)) and an (n + m)² Gram matrix with n = Np·nu for the dense one.
///
/// Why a Riccati-based dual method rather than CHOLMOD on the banded KKT: the stage blocks are
/// small and dense (nx + nu ≈ 12), where a Riccati sweep beats a general sparse factorisation
/// with its symbolic analysis and indirection; the dual method never changes the factorisation
/// (constraints enter only through the small Gram matrix), so no factor updates/downdates are
/// needed; and it keeps the iteration identical to the dense solver, so both take the same
/// decisions on degenerate problems and exchange warm starts.
#pragma once

#include <Eigen/Cholesky>
#include <vector>

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/detail/dual_active_set.hpp"
#include "gpmpc/qp/detail/dual_solver_base.hpp"
#include "gpmpc/qp/sparse/model.hpp"
#include "gpmpc/qp/sparse/results.hpp"
#include "gpmpc/qp/stage_qp.hpp"

namespace gpmpc::qp::sparse {

/// Riccati-based dual active-set solver. setup() allocates and factorises; update() and
/// solve() do not throw (after setup), and update() with vectors only and solve() do not
/// allocate: data they cannot take come back as the status of the next solve (invalid_data,
/// not_convex).
class Solver : private detail::DualSolverBase<Result> {
 public:
  Solver() = default;
  /// Same as setup(qp, settings).
  explicit Solver(const StageQp& qp, const Settings& settings = {}) { setup(qp, settings); }

  /// Validates and copies the problem, builds the constraint table, sizes every workspace and
  /// computes the Riccati factorisation. A condensed Hessian that is not positive definite (a
  /// Riccati pivot R̄_i is not) is not an error here: solve() returns not_convex until an
  /// update(Change::all) brings one that is.
  /// \throws std::invalid_argument for bad data (naming stage and field).
  void setup(const StageQp& qp, const Settings& settings = {});

  /// Takes new data of the structure of setup(). Change::vectors copies x₀, c, q, r and all
  /// bounds and costs one Riccati solve, without allocating; Change::all also copies the
  /// matrices and refactorises (O(Np·(nx + nu)³)). Never throws after setup: data of another
  /// structure or with a NaN (or an infinite entry outside the bounds) are not taken, and the
  /// solves return invalid_data until an update is taken (a Change::all one if the refused
  /// update was Change::all); matrices whose condensed Hessian is not positive definite are
  /// taken (the solves return not_convex).
  /// \throws std::logic_error before setup().
  void update(const StageQp& qp, Change what);

  /// Cold solve from the empty active set. Does not allocate.
  Status solve();

  /// Warm solve from an active set in the shared indexing (e.g. the previous result's, or a
  /// dense solver's). Does not allocate. An active set whose sizes are not Np·nu and m gives
  /// invalid_data.
  Status solve(const ActiveSet& warm);

  /// Result of the last solve.
  const Result& result() const { return result_; }
  /// The settings of setup() or set_settings().
  const Settings& settings() const { return settings_; }
  /// Changes the settings without a new setup.
  void set_settings(const Settings& s) { settings_ = s; }
  /// The problem data of the last setup/update (a copy).
  const StageQp& problem() const { return qp_; }
  /// The constraint table (shared indexing).
  const ConstraintMap& constraints() const { return map_; }

 private:
  const Stage& stage(Index i) const { return qp_.stages[static_cast<std::size_t>(i)]; }

  /// Whether the vector data have the sizes of setup and no NaN (bounds may be infinite; x0,
  /// c, q, r may not).
  bool vectors_valid(const StageQp& qp) const;

  /// Riccati factorisation (backward): P_N = Q_N; R̄ = R + BᵀPB, S̄ = S + BᵀPA, K = −R̄⁻¹S̄,
  /// P_i = Q + AᵀPA + S̄ᵀK. R̄_i are the Schur complements of the condensed Hessian (its block
  /// LDLᵀ from the last stage), so they are PD exactly when the condensed H is.
  ///
  /// The stage blocks are tiny (nx + nu ≲ 12): every product is coefficient-based (lazyProduct)
  /// and R̄⁻¹ is formed once from its Cholesky factor, because the setup of Eigen's blocked
  /// GEMM and triangular solves costs more than the arithmetic at these sizes (with A(p)
  /// changing every LPV iteration this runs once per QP). False if a pivot R̄_i is not
  /// positive definite within settings_.definite_tolerance (the stages before i are then left
  /// as they were).
  bool factorize();

  /// Declares to the dual iteration every input u_i[c] that nothing couples to the other
  /// variables: B's column c, S's row c and R's row c off the diagonal are zero, and at most two
  /// polytopic rows of stage i use it (Settings::implicit_decoupled_bounds). Its G_kk is
  /// R̄_i⁻¹(c, c) = 1/R_i(c, c), which the Riccati solve of its bound would give.
  void declare_decoupled();

  /// out = −R̄⁻¹ from the lower Cholesky factor L of R̄ (only its lower triangle is read):
  /// Linv_ = L⁻¹ by forward substitution, R̄⁻¹ = L⁻ᵀL⁻¹. O(nu³), no allocation.
  void negative_inverse(const MatrixXd& L, MatrixXd& out);

  /// Full Riccati solve with gradient (GX_, GU_), the affine terms c and x₀: (X_, U_) =
  /// argmin ½zᵀHz + gᵀz s.t. x_{i+1} = A x + B u + c, x₀ given. O(Np·nx·(nx + nu)).
  /// Backward: p̄ = p_{i+1} + P_{i+1}cᵢ, kᵢ = −R̄⁻¹(gu + Bᵀp̄), pᵢ = gx + (A + BK)ᵀp̄ + Kᵀgu.
  void solve_full();

  /// (Xh_, Uh_) = P aₖ: the homogeneous solve (x₀ = 0, c = 0) with gradient −aₖ, which is
  /// nonzero at one stage j only, so the backward sweep starts at j.
  void solve_unit(Index k);

  /// Bounds, the unconstrained minimiser z_u and its constraint values.
  void refresh_vectors();

  /// GX_, GU_ = (q, r) (+ Σ yₖaₖ over the active set if with_active, + the bounds held
  /// implicitly if also with_implicit).
  void gradient_from_multipliers(bool with_active, bool with_implicit = true);

  friend class detail::DualActiveSet;  // calls the backend functions below

  // Backend of the dual iteration (qp/detail/dual_active_set.hpp). A Gram column is one
  // homogeneous Riccati solve with the gradient −aₖ; the Gram matrix of the active set is kept
  // (gram_), since its entries cannot be re-read from a precomputed matrix as in the dense
  // solver.
  void gram_column(Index k, VectorXd& col, double& gkk);
  double gram(Index t, Index c) const { return gram_(t, c); }
  void appended(Index q, const VectorXd& col, double gkk) { gram_.append(q, col, gkk); }
  void removed(Index r, Index q) { gram_.remove(r, q); }
  /// v = the values of all constraints at z(λ) of the active set (the dual iteration moves the
  /// bounds held implicitly): one Riccati solve (none at λ = 0).
  void constraint_values(VectorXd& v);
  /// (X_, U_) = z(λ).
  void primal();
  double constraint_value(Index k) const { return map_.value(qp_, k, X_, U_); }

  friend class detail::DualSolverBase<Result>;  // calls finish()

  /// The rest of the result at z(λ) (already at hand when the iteration ended optimal), after
  /// the refinement of the active equalities: multipliers, trajectories and objective.
  void finish();

  /// Stage-wise cost at (X_, U_), without temporaries.
  double objective();

  StageQp qp_;
  ConstraintMap map_;
  Index nx_ = 0, nu_ = 0, N_ = 0, n_ = 0, nc_ = 0;
  // Riccati factorisation, per stage.
  std::vector<MatrixXd> P_, K_, Sbar_;
  std::vector<Eigen::LLT<MatrixXd>> llt_;
  std::vector<MatrixXd> Acl_, Lb_, Rinv_;  ///< A + BK, −R̄⁻¹Bᵀ, −R̄⁻¹ per stage
  MatrixXd Pc_;                            ///< nx × Np, P_{i+1}cᵢ (vector data)
  MatrixXd BtP_, AtP_, Rbar_, Pt_, Linv_;
  VectorXd p_, pbar_, tu_, tx_, gx_, gu_;
  MatrixXd kk_, X_, U_, Xh_, Uh_, GX_, GU_;
  // Over the nc_ = Np·nu + m constraints of the dual iteration (convex_: every Riccati pivot
  // is positive definite).
  detail::ActiveGram gram_;       ///< Gram matrix of the active set
  std::vector<Index> first_row_;  ///< per stage, the constraint index of its first polytopic row
};

}  // namespace gpmpc::qp::sparse
