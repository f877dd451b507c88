/// \file
/// Dense dual active-set QP solver (Goldfarb–Idnani, in the DAQP form of Arnström, Bemporad
/// and Axehill 2022: the active set is factorised as LDLᵀ of its Gram matrix in the H⁻¹ metric,
/// updated row by row when a constraint enters or leaves).
///
/// Problem (dense::Qp): min ½xᵀHx + fᵀx s.t. lower ≤ A x ≤ upper, lb ≤ x ≤ ub, H ≻ 0.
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
#pragma once

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/dense/model.hpp"
#include "gpmpc/qp/dense/results.hpp"

namespace gpmpc::qp::dense {

/// Dense dual active-set solver. setup() allocates and factorises; solve() does not allocate.
///
/// Constraint indices inside the solver: k ∈ [0, n) is the bound on x_k, k ∈ [n, n + m) the
/// general row k − n.
class Solver {
 public:
  Solver() = default;
  /// Same as setup(qp, settings).
  explicit Solver(const Qp& qp, const Settings& settings = {}) { setup(qp, settings); }

  /// Validates the problem, factorises H (Cholesky), builds the Gram matrix of all constraints
  /// and sizes every workspace for n variables, m rows.
  /// \throws std::invalid_argument for bad sizes, NaN, or H not positive definite.
  void setup(const Qp& qp, const Settings& settings = {}) {
    qp.validate();
    settings_ = settings;
    n_ = qp.n();
    m_ = qp.m();
    const Index nc = n_ + m_;
    H_ = qp.H;
    A_ = qp.A;
    llt_.compute(H_);
    // A pivot below 1e-8·sqrt(max Hᵢᵢ) means cond(H) ≳ 1e16: the solve would be noise.
    if (llt_.info() != Eigen::Success ||
        (n_ > 0 && !(llt_.matrixLLT().diagonal().minCoeff() >
                     1e-8 * std::sqrt(H_.diagonal().maxCoeff()))))
      throw std::invalid_argument("dense QP: H is not positive definite");
    // G = Ā H⁻¹ Āᵀ = WᵀW with W = L⁻¹ Āᵀ; the rank update keeps G exactly symmetric.
    MatrixXd W(n_, nc);
    W.leftCols(n_).setIdentity();
    W.rightCols(m_) = A_.transpose();
    llt_.matrixL().solveInPlace(W);
    G_.setZero(nc, nc);
    G_.selfadjointView<Eigen::Lower>().rankUpdate(W.transpose());
    G_.triangularView<Eigen::StrictlyUpper>() = G_.transpose();

    f_.resize(n_);
    bl_.resize(nc);
    bu_.resize(nc);
    xu_.resize(n_);
    vu_.resize(nc);
    v_.resize(nc);
    side_.assign(static_cast<std::size_t>(nc), Side::inactive);
    ignored_.assign(static_cast<std::size_t>(nc), 0);
    const Index cap = n_ + 1;
    act_.assign(static_cast<std::size_t>(cap), 0);
    Lt_.setZero(cap, cap);
    D_.setZero(cap);
    lam_.setZero(cap);
    lam_star_.setZero(cap);
    p_.setZero(cap);
    z_.setZero(cap);
    lnew_.setZero(cap);
    rhs_.setZero(n_);
    result_ = Result{};
    result_.x.setZero(n_);
    result_.y_bounds.setZero(n_);
    result_.y_rows.setZero(m_);
    result_.active.bounds.assign(static_cast<std::size_t>(n_), Side::inactive);
    result_.active.rows.assign(static_cast<std::size_t>(m_), Side::inactive);
    is_set_up_ = true;
    update_vectors(qp);
  }

  /// Takes the vector data (f, lower, upper, lb, ub, constant) of `qp`, whose H and A must be
  /// those given to setup() (not checked: that would cost as much as the update). Costs one
  /// Cholesky solve and one product with A. Does not allocate.
  /// \throws std::invalid_argument for sizes that differ from setup or NaN.
  void update_vectors(const Qp& qp) {
    if (!is_set_up_) throw std::logic_error("dense::Solver::update_vectors before setup");
    if (qp.n() != n_ || qp.m() != m_)
      throw std::invalid_argument("dense::Solver::update_vectors: sizes differ from setup");
    qp.validate_vectors();
    f_ = qp.f;
    constant_ = qp.constant;
    bl_.head(n_) = qp.lb;
    bl_.tail(m_) = qp.lower;
    bu_.head(n_) = qp.ub;
    bu_.tail(m_) = qp.upper;
    inconsistent_bounds_ = (bl_.array() > bu_.array()).any();
    xu_ = -f_;
    llt_.solveInPlace(xu_);
    vu_.head(n_) = xu_;
    vu_.tail(m_).noalias() = A_ * xu_;
  }

  /// Cold solve from the empty active set. Does not allocate.
  Status solve() { return run(nullptr); }

  /// Warm solve starting from `warm` (e.g. the previous result's active set): its entries
  /// whose bound is finite and that are linearly independent of the earlier ones are
  /// factorised first; wrong guesses are dropped by the iterations. A dual method needs no
  /// primal starting point. Does not allocate.
  /// \throws std::invalid_argument if the active set's sizes are not n and m.
  Status solve(const ActiveSet& warm) {
    if (static_cast<Index>(warm.bounds.size()) != n_ || static_cast<Index>(warm.rows.size()) != m_)
      throw std::invalid_argument("dense::Solver::solve: warm-start active set has wrong sizes");
    return run(&warm);
  }

  /// Result of the last solve.
  const Result& result() const { return result_; }
  const Settings& settings() const { return settings_; }
  /// Changes the settings without a new setup.
  void set_settings(const Settings& s) { settings_ = s; }
  Index n() const { return n_; }
  Index m() const { return m_; }

 private:
  double bound(Index k, Side s) const { return s == Side::upper ? bu_[k] : bl_[k]; }
  static double sign(Side s) { return s == Side::upper ? 1.0 : -1.0; }

  /// Computes the new LDLᵀ row of constraint k at side s into lnew_/pivot; appends it if the
  /// pivot is not (numerically) zero.
  bool append(Index k, Side s) {
    const double sk = sign(s);
    for (Index c = 0; c < q_; ++c) z_[c] = sk * sign(side_[act_[c]]) * G_(act_[c], k);
    double pivot = G_(k, k);
    for (Index c = 0; c < q_; ++c) {
      z_[c] -= Lt_.col(c).head(c).dot(z_.head(c));
      lnew_[c] = z_[c] / D_[c];
      pivot -= z_[c] * lnew_[c];
    }
    // With n active constraints x is fixed: any further one is dependent, whatever rounding says.
    if (q_ >= n_ || !(pivot > settings_.singular_tolerance * G_(k, k))) return false;
    Lt_.col(q_).head(q_) = lnew_.head(q_);
    D_[q_] = pivot;
    act_[q_] = k;
    side_[k] = s;
    ++q_;
    return true;
  }

  /// Removes the active constraint at position r and refactorises the rows after it (the
  /// leading rows of an LDLᵀ factor do not depend on later ones).
  void remove(Index r) {
    side_[act_[r]] = Side::inactive;
    for (Index c = r; c + 1 < q_; ++c) {
      act_[c] = act_[c + 1];
      lam_[c] = lam_[c + 1];
    }
    --q_;
    for (Index c = r; c < q_; ++c) {
      const Index k = act_[c];
      const double sk = sign(side_[k]);
      double pivot = G_(k, k);
      for (Index t = 0; t < c; ++t) {
        z_[t] = sk * sign(side_[act_[t]]) * G_(act_[t], k);
        z_[t] -= Lt_.col(t).head(t).dot(z_.head(t));
        Lt_(t, c) = z_[t] / D_[t];
        pivot -= z_[t] * Lt_(t, c);
      }
      D_[c] = pivot;
    }
  }

  /// λ* = G̃_W⁻¹ d̃_W, the multipliers that make every active constraint hold with equality.
  void solve_multipliers() {
    for (Index c = 0; c < q_; ++c) {
      const Index k = act_[c];
      const Side s = side_[k];
      z_[c] = sign(s) * (vu_[k] - bound(k, s));
    }
    ldl_solve(lam_star_);
  }

  /// out = G̃_W⁻¹ z_ (z_ holds the right-hand side and is overwritten).
  void ldl_solve(VectorXd& out) {
    for (Index c = 0; c < q_; ++c) z_[c] -= Lt_.col(c).head(c).dot(z_.head(c));
    for (Index c = q_ - 1; c >= 0; --c) {
      double t = z_[c] / D_[c];
      for (Index r = c + 1; r < q_; ++r) t -= Lt_(c, r) * out[r];
      out[c] = t;
    }
  }

  /// x = −H⁻¹(f + Āᵀy) for the current λ, y the signed multipliers.
  void primal_from_multipliers() {
    Result& r = result_;
    r.y_bounds.setZero();
    r.y_rows.setZero();
    for (Index c = 0; c < q_; ++c) {
      const Index k = act_[c];
      const double y = sign(side_[k]) * lam_[c];
      if (k < n_) r.y_bounds[k] = y; else r.y_rows[k - n_] = y;
    }
    rhs_ = f_ + r.y_bounds;
    rhs_.noalias() += A_.transpose() * r.y_rows;
    r.x = -rhs_;
    llt_.solveInPlace(r.x);
  }

  /// v = Ā x(λ) for the current λ, O(q·(n + m)).
  void constraint_values() {
    v_ = vu_;
    for (Index c = 0; c < q_; ++c) v_.noalias() -= (sign(side_[act_[c]]) * lam_[c]) * G_.col(act_[c]);
  }

  /// Most violated inactive constraint (scaled violation), or −1.
  Index most_violated(Side& side) const {
    Index best = -1;
    double worst = 0.0;
    const Index nc = n_ + m_;
    for (Index k = 0; k < nc; ++k) {
      if (side_[k] != Side::inactive || ignored_[static_cast<std::size_t>(k)]) continue;
      const double up = (v_[k] - bu_[k]) / (1.0 + std::abs(bu_[k]));
      const double lo = (bl_[k] - v_[k]) / (1.0 + std::abs(bl_[k]));
      if (up > settings_.primal_tolerance && up > worst) {
        worst = up;
        best = k;
        side = Side::upper;
      }
      if (lo > settings_.primal_tolerance && lo > worst) {
        worst = lo;
        best = k;
        side = Side::lower;
      }
    }
    return best;
  }

  /// Whether an ignored constraint is violated by more than 100× the primal tolerance.
  bool ignored_violated() const {
    for (Index k = 0; k < n_ + m_; ++k) {
      if (!ignored_[static_cast<std::size_t>(k)]) continue;
      const double up = (v_[k] - bu_[k]) / (1.0 + std::abs(bu_[k]));
      const double lo = (bl_[k] - v_[k]) / (1.0 + std::abs(bl_[k]));
      if (std::max(up, lo) > 100.0 * settings_.primal_tolerance) return true;
    }
    return false;
  }

  Status run(const ActiveSet* warm) {
    if (!is_set_up_) return result_.status = Status::not_set_up;
    q_ = 0;
    std::fill(side_.begin(), side_.end(), Side::inactive);
    std::fill(ignored_.begin(), ignored_.end(), 0);
    int iterations = 0;
    Index just_added = -1;  // constraint appended by the previous iteration, λ still 0
    int resets = 0;
    Status status = Status::optimal;
    if (inconsistent_bounds_) {
      status = Status::infeasible;
    } else {
      if (warm != nullptr) {
        for (Index k = 0; k < n_ + m_; ++k) {
          const Side s = k < n_ ? warm->bounds[static_cast<std::size_t>(k)]
                                : warm->rows[static_cast<std::size_t>(k - n_)];
          if (s == Side::inactive || !std::isfinite(bound(k, s)) || q_ >= n_) continue;
          if (append(k, s)) lam_[q_ - 1] = 0.0;  // λ = 0 is dual feasible on any active set
        }
      }
      Index pending = -1;  // a constraint whose addition was singular
      Side pending_side = Side::inactive;
      double pending_lam = 0.0;
      for (;;) {
        if (iterations >= settings_.max_iterations) {
          status = Status::max_iterations;
          break;
        }
        ++iterations;
        const Index added_before = just_added;
        just_added = -1;
        if (pending < 0) {
          solve_multipliers();
          double lam_max = 0.0;
          for (Index c = 0; c < q_; ++c) lam_max = std::max(lam_max, lam_star_[c]);
          const double neg_tol = -settings_.dual_tolerance * (1.0 + lam_max);
          Index blocking = -1;
          double alpha = 1.0;
          for (Index c = 0; c < q_; ++c) {
            if (lam_star_[c] >= neg_tol) continue;
            const double a = lam_[c] / (lam_[c] - lam_star_[c]);  // λ + a(λ* − λ) hits 0
            if (blocking < 0 || a < alpha) {
              alpha = a;
              blocking = c;
            }
          }
          if (blocking < 0) {
            lam_.head(q_) = lam_star_.head(q_).cwiseMax(0.0);
            constraint_values();
            Side s = Side::inactive;
            const Index k = most_violated(s);
            if (k < 0) {
              // Ignored constraints must still hold to noise level once x has moved on;
              // otherwise reconsider them (a bounded number of times).
              if (ignored_violated() && resets < 3) {
                ++resets;
                std::fill(ignored_.begin(), ignored_.end(), 0);
                continue;
              }
              break;  // optimal
            }
            if (append(k, s)) {
              lam_[q_ - 1] = 0.0;
              just_added = k;
            } else {
              pending = k;
              pending_side = s;
              pending_lam = 0.0;
            }
          } else {
            for (Index c = 0; c < q_; ++c) lam_[c] += alpha * (lam_star_[c] - lam_[c]);
            // Adding a violated constraint gives it λ* > 0 in exact arithmetic; if it is
            // dropped at once, its violation was rounding noise (ill-conditioned H, weakly
            // active constraint). Ignoring it for the rest of this solve prevents an
            // add/drop cycle; it stays within noise of feasibility.
            if (act_[blocking] == added_before && blocking == q_ - 1 && lam_[blocking] == 0.0)
              ignored_[static_cast<std::size_t>(added_before)] = 1;
            remove(blocking);
          }
        } else {
          // Null-space direction of the dependent constraint: p_W = −L⁻ᵀ l, p_pending = 1.
          for (Index c = q_ - 1; c >= 0; --c) {
            double t = -lnew_[c];
            for (Index r = c + 1; r < q_; ++r) t -= Lt_(c, r) * p_[r];
            p_[c] = t;
          }
          Index blocking = -1;
          double alpha = 0.0;
          for (Index c = 0; c < q_; ++c) {
            if (!(p_[c] < 0.0)) continue;
            const double a = lam_[c] / -p_[c];
            if (blocking < 0 || a < alpha) {
              alpha = a;
              blocking = c;
            }
          }
          if (blocking < 0) {
            status = Status::infeasible;
            break;
          }
          for (Index c = 0; c < q_; ++c) lam_[c] = std::max(0.0, lam_[c] + alpha * p_[c]);
          pending_lam += alpha;
          remove(blocking);
          if (append(pending, pending_side)) {
            lam_[q_ - 1] = pending_lam;
            pending = -1;
          }
        }
      }
    }
    finish(status, iterations);
    return status;
  }

  /// Fills the result from the active set and λ; x is recomputed from the Cholesky factor
  /// (more accurate than accumulating Gram columns).
  void finish(Status status, int iterations) {
    Result& r = result_;
    r.status = status;
    r.iterations = iterations;
    std::fill(r.active.bounds.begin(), r.active.bounds.end(), Side::inactive);
    std::fill(r.active.rows.begin(), r.active.rows.end(), Side::inactive);
    for (Index c = 0; c < q_; ++c) {
      const Index k = act_[c];
      if (k < n_) r.active.bounds[static_cast<std::size_t>(k)] = side_[k];
      else r.active.rows[static_cast<std::size_t>(k - n_)] = side_[k];
    }
    primal_from_multipliers();
    // Iterative refinement of the active equalities: the Gram matrix carries the rounding
    // of H⁻¹ (cond(H)·ε), the residual Ā_W x − b_W computed from x does not. Two steps
    // G̃_W δλ = s∘(Ā_W x − b_W) bring the active constraints to working accuracy.
    // Skipped when the residual is already far below the primal tolerance (the common,
    // well-conditioned case: it saves two solves with the factor of H).
    for (int step = 0; step < 2 && q_ > 0; ++step) {
      double worst = 0.0;
      for (Index c = 0; c < q_; ++c) {
        const Index k = act_[c];
        const double value = k < n_ ? r.x[k] : A_.row(k - n_).dot(r.x);
        const double b = bound(k, side_[k]);
        z_[c] = sign(side_[k]) * (value - b);
        worst = std::max(worst, std::abs(z_[c]) / (1.0 + std::abs(b)));
      }
      if (!(worst > 1e-3 * settings_.primal_tolerance)) break;
      ldl_solve(p_);
      lam_.head(q_) += p_.head(q_);
      primal_from_multipliers();
    }
    // H x = −(f + Āᵀy), so ½xᵀHx = −½xᵀ(f + Āᵀy): no product with H needed.
    r.objective = -0.5 * r.x.dot(rhs_) + f_.dot(r.x) + constant_;
  }

  Settings settings_;
  Index n_ = 0, m_ = 0;
  bool is_set_up_ = false;
  bool inconsistent_bounds_ = false;
  MatrixXd H_, A_;
  Eigen::LLT<MatrixXd> llt_;
  MatrixXd G_;            ///< (n+m)², Gram matrix Ā H⁻¹ Āᵀ.
  VectorXd f_, bl_, bu_;  ///< f (n); lower/upper bounds of all n + m constraints.
  double constant_ = 0.0;
  VectorXd xu_;           ///< n, unconstrained minimiser −H⁻¹ f.
  VectorXd vu_, v_;       ///< n + m, Ā x_u and Ā x(λ).
  std::vector<Side> side_;
  std::vector<char> ignored_;  ///< constraints whose violation proved to be rounding noise
  std::vector<Index> act_;  ///< active constraint indices, in factor order (q_ of them).
  Index q_ = 0;
  MatrixXd Lt_;             ///< transposed unit lower LDLᵀ factor of G̃_W: column c = row c of L.
  VectorXd D_, lam_, lam_star_, p_, z_, lnew_, rhs_;
  Result result_;
};

}  // namespace gpmpc::qp::dense
