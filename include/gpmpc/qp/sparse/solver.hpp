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
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/detail/dual_active_set.hpp"
#include "gpmpc/qp/sparse/model.hpp"
#include "gpmpc/qp/sparse/results.hpp"
#include "gpmpc/qp/stage_qp.hpp"

namespace gpmpc::qp::sparse {

/// Riccati-based dual active-set solver. setup() allocates and factorises; update() and
/// solve() do not throw (after setup), and update() with vectors only and solve() do not
/// allocate: data they cannot take come back as the status of the next solve (invalid_data,
/// not_convex).
class Solver {
 public:
  Solver() = default;
  /// Same as setup(qp, settings).
  explicit Solver(const StageQp& qp, const Settings& settings = {}) { setup(qp, settings); }

  /// Validates and copies the problem, builds the constraint table, sizes every workspace and
  /// computes the Riccati factorisation. A condensed Hessian that is not positive definite (a
  /// Riccati pivot R̄_i is not) is not an error here: solve() returns not_convex until an
  /// update(Change::all) brings one that is.
  /// \throws std::invalid_argument for bad data (naming stage and field).
  void setup(const StageQp& qp, const Settings& settings = {}) {
    qp.validate();
    if (qp.has_soft_rows())
      throw std::invalid_argument(
          "sparse solver: soft rows are solved through RiccatiSolver (qp/soft_lifting.hpp)");
    settings_ = settings;
    qp_ = qp;
    map_.setup(qp_);
    nx_ = qp.nx;
    nu_ = qp.nu;
    N_ = qp.horizon();
    n_ = N_ * nu_;
    nc_ = map_.size();
    const std::size_t Ns = static_cast<std::size_t>(N_);
    P_.assign(Ns + 1, MatrixXd::Zero(nx_, nx_));
    K_.assign(Ns, MatrixXd::Zero(nu_, nx_));
    Sbar_.assign(Ns, MatrixXd::Zero(nu_, nx_));
    // A computed prototype: LLT(size) leaves its info flag uninitialised, and copying it reads it.
    llt_.assign(Ns, Eigen::LLT<MatrixXd>(MatrixXd::Identity(nu_, nu_)));
    Acl_.assign(Ns, MatrixXd::Zero(nx_, nx_));
    Lb_.assign(Ns, MatrixXd::Zero(nu_, nx_));
    Rinv_.assign(Ns, MatrixXd::Zero(nu_, nu_));
    Pc_.setZero(nx_, N_);
    BtP_.resize(nu_, nx_);
    AtP_.resize(nx_, nx_);
    Rbar_.resize(nu_, nu_);
    Pt_.resize(nx_, nx_);
    Linv_.resize(nu_, nu_);
    p_.resize(nx_);
    pbar_.resize(nx_);
    tu_.resize(nu_);
    tx_.resize(nx_);
    gx_.resize(nx_);
    gu_.resize(nu_);
    kk_.setZero(nu_, N_);
    X_.setZero(nx_, N_ + 1);
    U_.setZero(nu_, N_);
    Xh_.setZero(nx_, N_ + 1);
    Uh_.setZero(nu_, N_);
    GX_.setZero(nx_, N_ + 1);
    GU_.setZero(nu_, N_);
    gram_.resize(n_ + 1);
    das_.resize(nc_, n_);
    first_row_.assign(Ns + 1, -1);
    for (Index k = nc_ - 1; k >= map_.bounds(); --k)
      if (map_[k].kind == Kind::polytope) first_row_[static_cast<std::size_t>(map_[k].stage)] = k;
    result_ = Result{};
    result_.u.setZero(nu_, N_);
    result_.x.setZero(nx_, N_ + 1);
    result_.y_bounds.setZero(map_.bounds());
    result_.y_rows.setZero(map_.rows());
    result_.active.bounds.assign(static_cast<std::size_t>(map_.bounds()), Side::inactive);
    result_.active.rows.assign(static_cast<std::size_t>(map_.rows()), Side::inactive);
    is_set_up_ = true;
    matrices_valid_ = vectors_valid_ = true;
    convex_ = factorize();
    if (convex_) refresh_vectors();
  }

  /// Takes new data of the structure of setup(). Change::vectors copies x₀, c, q, r and all
  /// bounds and costs one Riccati solve, without allocating; Change::all also copies the
  /// matrices and refactorises (O(Np·(nx + nu)³)). Never throws after setup: data of another
  /// structure or with a NaN (or an infinite entry outside the bounds) are not taken, and the
  /// solves return invalid_data until an update is taken (a Change::all one if the refused
  /// update was Change::all); matrices whose condensed Hessian is not positive definite are
  /// taken (the solves return not_convex).
  /// \throws std::logic_error before setup().
  void update(const StageQp& qp, Change what) {
    if (!is_set_up_) throw std::logic_error("sparse::Solver::update before setup");
    const bool valid = map_.has_structure_of_setup(qp) && !qp.has_soft_rows() &&
                       (what == Change::all ? qp.is_valid() : vectors_valid(qp));
    vectors_valid_ = valid;
    if (what == Change::all) matrices_valid_ = valid;
    if (!valid) return;
    if (what == Change::all) {
      qp_ = qp;  // same sizes: Eigen assignments reuse the storage
      convex_ = factorize();
    } else {
      qp_.copy_vectors_from(qp);
    }
    if (convex_) refresh_vectors();  // the vectors' solves wait for a definite factorisation
  }

  /// Cold solve from the empty active set. Does not allocate.
  Status solve() { return run(nullptr); }

  /// Warm solve from an active set in the shared indexing (e.g. the previous result's, or a
  /// dense solver's). Does not allocate. An active set whose sizes are not Np·nu and m gives
  /// invalid_data.
  Status solve(const ActiveSet& warm) {
    if (static_cast<Index>(warm.bounds.size()) != map_.bounds() ||
        static_cast<Index>(warm.rows.size()) != map_.rows())
      return refuse(is_set_up_ ? Status::invalid_data : Status::not_set_up);
    return run(&warm);
  }

  /// Result of the last solve.
  const Result& result() const { return result_; }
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
  bool vectors_valid(const StageQp& qp) const {
    auto bad = [](const VectorXd& v, Index n, bool inf_ok) {
      if (v.size() != n) return true;
      for (Index k = 0; k < n; ++k)
        if (std::isnan(v[k]) || (!inf_ok && std::isinf(v[k]))) return true;
      return false;
    };
    bool wrong = bad(qp.x0, nx_, false) || bad(qp.terminal.q, nx_, false) ||
                 bad(qp.terminal.lower, qp.terminal.D.rows(), true) ||
                 bad(qp.terminal.upper, qp.terminal.D.rows(), true) ||
                 bad(qp.terminal.x_lower, nx_, true) || bad(qp.terminal.x_upper, nx_, true);
    for (Index i = 0; i < N_ && !wrong; ++i) {
      const Stage& s = qp.stages[static_cast<std::size_t>(i)];
      const Index nc = s.D.rows();
      wrong = bad(s.c, nx_, false) || bad(s.q, nx_, false) || bad(s.r, nu_, false) ||
              bad(s.lower, nc, true) || bad(s.upper, nc, true) || bad(s.u_lower, nu_, true) ||
              bad(s.u_upper, nu_, true) || bad(s.x_lower, nx_, true) || bad(s.x_upper, nx_, true);
    }
    return !wrong;
  }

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
  bool factorize() {
    P_[static_cast<std::size_t>(N_)] = qp_.terminal.Q;
    for (Index i = N_ - 1; i >= 0; --i) {
      const std::size_t is = static_cast<std::size_t>(i);
      const Stage& s = stage(i);
      const MatrixXd& Pn = P_[is + 1];
      BtP_.noalias() = s.B.transpose().lazyProduct(Pn);
      Rbar_ = s.R;
      Rbar_.noalias() += BtP_.lazyProduct(s.B);
      Sbar_[is].noalias() = BtP_.lazyProduct(s.A);
      if (s.S.size() != 0) Sbar_[is] += s.S;
      llt_[is].compute(Rbar_);
      if (llt_[is].info() != Eigen::Success ||
          !(llt_[is].matrixLLT().diagonal().minCoeff() >
            settings_.definite_tolerance * std::sqrt(std::max(Rbar_.diagonal().maxCoeff(), 0.0))))
        return false;
      // The solves use the closed loop A + BK, −R̄⁻¹Bᵀ and −R̄⁻¹: fewer products per stage.
      negative_inverse(llt_[is].matrixLLT(), Rinv_[is]);
      K_[is].noalias() = Rinv_[is].lazyProduct(Sbar_[is]);
      AtP_.noalias() = s.A.transpose().lazyProduct(Pn);
      P_[is] = s.Q;
      P_[is].noalias() += AtP_.lazyProduct(s.A);
      P_[is].noalias() += Sbar_[is].transpose().lazyProduct(K_[is]);
      Pt_ = P_[is].transpose();
      P_[is] = 0.5 * (P_[is] + Pt_);
      Acl_[is] = s.A;
      Acl_[is].noalias() += s.B.lazyProduct(K_[is]);
      Lb_[is].noalias() = Rinv_[is].lazyProduct(s.B.transpose());
    }
    declare_decoupled();
    return true;
  }

  /// Declares to the dual iteration every input u_i[c] that nothing couples to the other
  /// variables: B's column c, S's row c and R's row c off the diagonal are zero, and at most two
  /// polytopic rows of stage i use it (Settings::implicit_decoupled_bounds). Its G_kk is
  /// R̄_i⁻¹(c, c) = 1/R_i(c, c), which the Riccati solve of its bound would give.
  void declare_decoupled() {
    das_.clear_decoupled();
    for (Index i = 0; i < N_; ++i) {
      const Stage& s = stage(i);
      const Index first = first_row_[static_cast<std::size_t>(i)];
      for (Index c = 0; c < nu_; ++c) {
        bool coupled = !s.B.col(c).isZero(0.0) || (s.S.size() != 0 && !s.S.row(c).isZero(0.0));
        for (Index j = 0; j < nu_ && !coupled; ++j) coupled = j != c && s.R(c, j) != 0.0;
        if (coupled) continue;
        Index rows[2] = {-1, -1};
        double coef[2] = {0.0, 0.0};
        int count = 0;
        for (Index r = 0; r < s.E.rows() && count <= 2; ++r) {
          if (s.E(r, c) == 0.0) continue;
          if (count < 2) {
            rows[count] = first + r;
            coef[count] = s.E(r, c);
          }
          ++count;
        }
        if (count <= 2)
          das_.add_decoupled(i * nu_ + c, -Rinv_[static_cast<std::size_t>(i)](c, c), rows, coef,
                             count);
      }
    }
    das_.finish_decoupled();
  }

  /// out = −R̄⁻¹ from the lower Cholesky factor L of R̄ (only its lower triangle is read):
  /// Linv_ = L⁻¹ by forward substitution, R̄⁻¹ = L⁻ᵀL⁻¹. O(nu³), no allocation.
  void negative_inverse(const MatrixXd& L, MatrixXd& out) {
    Linv_.setZero();
    for (Index j = 0; j < nu_; ++j) {
      Linv_(j, j) = 1.0 / L(j, j);
      for (Index r = j + 1; r < nu_; ++r) {
        double t = 0.0;
        for (Index k = j; k < r; ++k) t += L(r, k) * Linv_(k, j);
        Linv_(r, j) = -t / L(r, r);
      }
    }
    out.noalias() = -(Linv_.transpose().lazyProduct(Linv_));
  }

  /// Full Riccati solve with gradient (GX_, GU_), the affine terms c and x₀: (X_, U_) =
  /// argmin ½zᵀHz + gᵀz s.t. x_{i+1} = A x + B u + c, x₀ given. O(Np·nx·(nx + nu)).
  /// Backward: p̄ = p_{i+1} + P_{i+1}cᵢ, kᵢ = −R̄⁻¹(gu + Bᵀp̄), pᵢ = gx + (A + BK)ᵀp̄ + Kᵀgu.
  void solve_full() {
    p_ = GX_.col(N_);
    for (Index i = N_ - 1; i >= 0; --i) {
      const std::size_t is = static_cast<std::size_t>(i);
      pbar_ = p_ + Pc_.col(i);
      kk_.col(i).noalias() = Rinv_[is].lazyProduct(GU_.col(i));
      kk_.col(i).noalias() += Lb_[is].lazyProduct(pbar_);
      p_ = GX_.col(i);
      p_.noalias() += Acl_[is].transpose().lazyProduct(pbar_);
      p_.noalias() += K_[is].transpose().lazyProduct(GU_.col(i));
    }
    X_.col(0) = qp_.x0;
    for (Index i = 0; i < N_; ++i) {
      const Stage& s = stage(i);
      U_.col(i) = kk_.col(i);
      U_.col(i).noalias() += K_[static_cast<std::size_t>(i)].lazyProduct(X_.col(i));
      X_.col(i + 1) = s.c;
      X_.col(i + 1).noalias() += s.A.lazyProduct(X_.col(i));
      X_.col(i + 1).noalias() += s.B.lazyProduct(U_.col(i));
    }
  }

  /// (Xh_, Uh_) = P aₖ: the homogeneous solve (x₀ = 0, c = 0) with gradient −aₖ, which is
  /// nonzero at one stage j only, so the backward sweep starts at j.
  void solve_unit(Index k) {
    const Index j = map_[k].stage;
    map_.stage_gradient(qp_, k, -1.0, gx_, gu_);
    Index start = N_ - 1;
    if (j == N_) {
      p_ = gx_;
    } else {
      const std::size_t js = static_cast<std::size_t>(j);
      kk_.col(j).noalias() = Rinv_[js].lazyProduct(gu_);
      p_ = gx_;
      p_.noalias() += K_[js].transpose().lazyProduct(gu_);
      start = j - 1;
    }
    for (Index i = start; i >= 0; --i) {
      const std::size_t is = static_cast<std::size_t>(i);
      kk_.col(i).noalias() = Lb_[is].lazyProduct(p_);
      pbar_ = p_;
      p_.noalias() = Acl_[is].transpose().lazyProduct(pbar_);
    }
    Xh_.col(0).setZero();
    for (Index i = 0; i < N_; ++i) {
      const Stage& s = stage(i);
      if (i <= j)
        Uh_.col(i) = kk_.col(i);
      else
        Uh_.col(i).setZero();
      Uh_.col(i).noalias() += K_[static_cast<std::size_t>(i)].lazyProduct(Xh_.col(i));
      Xh_.col(i + 1).noalias() = s.A.lazyProduct(Xh_.col(i));
      Xh_.col(i + 1).noalias() += s.B.lazyProduct(Uh_.col(i));
    }
  }

  /// Bounds, the unconstrained minimiser z_u and its constraint values.
  void refresh_vectors() {
    for (Index i = 0; i < N_; ++i)
      Pc_.col(i).noalias() = P_[static_cast<std::size_t>(i + 1)].lazyProduct(stage(i).c);
    map_.read_bounds(qp_, das_.lower, das_.upper);
    gradient_from_multipliers(false);
    solve_full();
    for (Index k = 0; k < nc_; ++k) das_.vu[k] = map_.value(qp_, k, X_, U_);
  }

  /// GX_, GU_ = (q, r) (+ Σ yₖaₖ over the active set if with_active, + the bounds held
  /// implicitly if also with_implicit).
  void gradient_from_multipliers(bool with_active, bool with_implicit = true) {
    for (Index i = 0; i < N_; ++i) {
      GX_.col(i) = stage(i).q;
      GU_.col(i) = stage(i).r;
    }
    GX_.col(N_) = qp_.terminal.q;
    if (!with_active) return;
    for (Index c = 0; c < das_.size(); ++c)
      map_.add_gradient(qp_, das_.active(c), das_.signed_multiplier(c), GX_, GU_);
    if (with_implicit)
      das_.for_each_implicit(
          [this](Index k, Side, double y) { GU_(map_[k].index, map_[k].stage) += y; });
  }

  friend class detail::DualActiveSet;  // calls the backend functions below

  // Backend of the dual iteration (qp/detail/dual_active_set.hpp). A Gram column is one
  // homogeneous Riccati solve with the gradient −aₖ; the Gram matrix of the active set is kept
  // (gram_), since its entries cannot be re-read from a precomputed matrix as in the dense
  // solver.
  void gram_column(Index k, VectorXd& col, double& gkk) {
    solve_unit(k);
    for (Index c = 0; c < das_.size(); ++c) col[c] = map_.value(qp_, das_.active(c), Xh_, Uh_);
    gkk = map_.value(qp_, k, Xh_, Uh_);
  }
  double gram(Index t, Index c) const { return gram_(t, c); }
  void appended(Index q, const VectorXd& col, double gkk) { gram_.append(q, col, gkk); }
  void removed(Index r, Index q) { gram_.remove(r, q); }
  /// v = the values of all constraints at z(λ) of the active set (the dual iteration moves the
  /// bounds held implicitly): one Riccati solve (none at λ = 0).
  void constraint_values(VectorXd& v) {
    if (das_.size() == 0) {
      gradient_from_multipliers(false);
      solve_full();
      v = das_.vu;
      return;
    }
    gradient_from_multipliers(true, /*with_implicit=*/false);
    solve_full();
    for (Index k = 0; k < nc_; ++k) v[k] = map_.value(qp_, k, X_, U_);
  }
  /// (X_, U_) = z(λ).
  void primal() {
    gradient_from_multipliers(true);
    solve_full();
  }
  double constraint_value(Index k) const { return map_.value(qp_, k, X_, U_); }

  Status run(const ActiveSet* warm) {
    if (!is_set_up_) return refuse(Status::not_set_up);
    if (!matrices_valid_ || !vectors_valid_) return refuse(Status::invalid_data);
    if (!convex_) return refuse(Status::not_convex);
    const Status status = das_.run(*this, warm, settings_);
    finish(status);
    return status;
  }

  /// A solve that did not run: the result keeps its z and multipliers, with `status` and no
  /// iteration.
  Status refuse(Status status) {
    result_.status = status;
    result_.iterations = 0;
    return status;
  }

  /// Fills the result at z(λ) (already at hand when the iteration ended optimal), after the
  /// refinement of the active equalities.
  void finish(Status status) {
    Result& r = result_;
    r.status = status;
    r.iterations = das_.iterations();
    const Index nb = map_.bounds();
    // The values of the iteration leave out the bounds held implicitly.
    if (!das_.values_current() || das_.uses_decoupled()) primal();
    das_.refine(*this, settings_);
    das_.write_active_set(r.active);
    r.y_bounds.setZero();
    r.y_rows.setZero();
    for (Index c = 0; c < das_.size(); ++c) {
      const Index k = das_.active(c);
      (k < nb ? r.y_bounds[k] : r.y_rows[k - nb]) = das_.signed_multiplier(c);
    }
    das_.for_each_implicit([&r](Index k, Side, double y) { r.y_bounds[k] = y; });
    r.u = U_;
    r.x = X_;
    r.objective = objective();
  }

  /// Stage-wise cost at (X_, U_), without temporaries.
  double objective() {
    double J = 0.0;
    for (Index i = 0; i < N_; ++i) {
      const Stage& s = stage(i);
      tx_.noalias() = s.Q.lazyProduct(X_.col(i));
      tu_.noalias() = s.R.lazyProduct(U_.col(i));
      J += 0.5 * X_.col(i).dot(tx_) + s.q.dot(X_.col(i)) + 0.5 * U_.col(i).dot(tu_) +
           s.r.dot(U_.col(i));
      if (s.S.size() != 0) {
        tu_.noalias() = s.S.lazyProduct(X_.col(i));
        J += U_.col(i).dot(tu_);
      }
    }
    tx_.noalias() = qp_.terminal.Q.lazyProduct(X_.col(N_));
    return J + 0.5 * X_.col(N_).dot(tx_) + qp_.terminal.q.dot(X_.col(N_));
  }

  Settings settings_;
  StageQp qp_;
  ConstraintMap map_;
  Index nx_ = 0, nu_ = 0, N_ = 0, n_ = 0, nc_ = 0;
  bool is_set_up_ = false;
  // Whether the last Change::all and the last update were taken: refused matrices stay refused
  // (the vectors were meant for them) until a Change::all is taken.
  bool matrices_valid_ = true, vectors_valid_ = true;
  bool convex_ = true;  ///< every Riccati pivot is positive definite (the factorisation holds)
  // Riccati factorisation, per stage.
  std::vector<MatrixXd> P_, K_, Sbar_;
  std::vector<Eigen::LLT<MatrixXd>> llt_;
  std::vector<MatrixXd> Acl_, Lb_, Rinv_;  ///< A + BK, −R̄⁻¹Bᵀ, −R̄⁻¹ per stage
  MatrixXd Pc_;                            ///< nx × Np, P_{i+1}cᵢ (vector data)
  MatrixXd BtP_, AtP_, Rbar_, Pt_, Linv_;
  VectorXd p_, pbar_, tu_, tx_, gx_, gu_;
  MatrixXd kk_, X_, U_, Xh_, Uh_, GX_, GU_;
  // Dual active-set state, over nc_ = Np·nu + m constraints.
  detail::DualActiveSet das_;
  detail::ActiveGram gram_;       ///< Gram matrix of the active set
  std::vector<Index> first_row_;  ///< per stage, the constraint index of its first polytopic row
  Result result_;
};

}  // namespace gpmpc::qp::sparse
