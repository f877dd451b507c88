/// \file
/// Internal: the dual active-set iteration (Goldfarb–Idnani in the DAQP form) shared by
/// dense::Solver (qp/dense/solver.hpp) and sparse::Solver (qp/sparse/solver.hpp). It holds the
/// active set W, the LDLᵀ factor of its signed Gram matrix G̃_W, the multipliers λ ≥ 0 and the
/// bounds of all constraints, and runs the loop of adds and drops. The two solvers differ only
/// in where a Gram entry aⱼᵀH⁻¹aₖ and the constraint values at x(λ) come from, which they
/// supply as a backend `B` with
///
///   void gram_column(Index k, VectorXd& col, double& gkk);
///                                // col[c] = a_{active(c)}ᵀH⁻¹aₖ for c < size(), gkk = aₖᵀH⁻¹aₖ
///   double gram(Index t, Index c) const;   // a_{active(t)}ᵀH⁻¹a_{active(c)}, positions t < c
///   void appended(Index q, const VectorXd& col, double gkk);  // aₖ entered at position q
///   void removed(Index r, Index q);        // position r of q leaves (before the refactor)
///   void constraint_values(VectorXd& v);   // v = Ā x(λ), all constraints, at the current λ
///   void primal();                         // x(λ) at the current λ (for the refinement)
///   double constraint_value(Index k) const;  // aₖᵀx at the x of the last primal()
///
/// Constraint indices k ∈ [0, n) are the bounds on the variables (ActiveSet::bounds), k ∈
/// [n, nc) the general rows (ActiveSet::rows). Nothing here allocates after resize().
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "gpmpc/qp/common.hpp"

namespace gpmpc::qp::detail {

/// +1 for the upper side, −1 for the lower: the signed constraint is sₖaₖ.
inline double sign(Side s) { return s == Side::upper ? 1.0 : -1.0; }

/// Active set, factor, multipliers and iteration of the dual method (see the file comment).
class DualActiveSet {
 public:
  /// Sizes every workspace for nc constraints on n variables (at most n + 1 active: the last
  /// one only tentatively). Allocates.
  void resize(Index nc, Index n) {
    n_ = n;
    nc_ = nc;
    lower.resize(nc);
    upper.resize(nc);
    vu.resize(nc);
    v.resize(nc);
    side_.assign(static_cast<std::size_t>(nc), Side::inactive);
    ignored_.assign(static_cast<std::size_t>(nc), 0);
    const Index cap = n + 1;
    act_.assign(static_cast<std::size_t>(cap), 0);
    q_ = 0;
    Lt_.setZero(cap, cap);
    for (VectorXd* w : {&D_, &lam_, &lam_star_, &p_, &z_, &lnew_, &gcol_}) w->setZero(cap);
  }

  VectorXd lower, upper;  ///< nc, bounds of every constraint (±∞: none), set by the solver.
  VectorXd vu;            ///< nc, Ā x_u, the constraint values at the unconstrained minimiser.
  VectorXd v;             ///< nc, Ā x(λ), written by the backend's constraint_values().

  /// Whether some lower > upper (the problem is infeasible without iterating).
  bool bounds_inconsistent() const { return (lower.array() > upper.array()).any(); }
  double bound(Index k, Side s) const { return s == Side::upper ? upper[k] : lower[k]; }

  /// Number of active constraints q.
  Index size() const { return q_; }
  /// Constraint at position c < size() of the factor.
  Index active(Index c) const { return act_[static_cast<std::size_t>(c)]; }
  Side side(Index k) const { return side_[static_cast<std::size_t>(k)]; }
  /// Signed multiplier y = s·λ of the constraint at position c (y > 0 at the upper side).
  double signed_multiplier(Index c) const { return sign(side(active(c))) * lam_[c]; }
  /// Whether the backend's last constraint_values() was at the final λ of run() (then x(λ)
  /// need not be recomputed).
  bool values_current() const { return values_current_; }

  /// The dual iteration from the empty set, or from `warm` (its entries with a finite bound
  /// that are independent of the earlier ones are factorised with λ = 0, which is dual
  /// feasible). Returns optimal, infeasible or max_iterations; the active set and λ stay for
  /// the solver's result and refine().
  template <class B>
  Status run(B& b, const ActiveSet* warm, const Settings& settings) {
    reset();
    if (bounds_inconsistent()) return Status::infeasible;
    if (warm != nullptr) {
      for (Index k = 0; k < nc_; ++k) {
        const Side s = k < n_ ? warm->bounds[static_cast<std::size_t>(k)]
                              : warm->rows[static_cast<std::size_t>(k - n_)];
        if (s == Side::inactive || !std::isfinite(bound(k, s)) || q_ >= n_) continue;
        if (append(b, k, s, settings)) lam_[q_ - 1] = 0.0;
      }
      cached_ = -1;
    }
    int iterations = 0;
    Index just_added = -1;  // constraint appended by the previous iteration, λ still 0
    int resets = 0;
    Index pending = -1;  // a constraint whose addition was singular
    Side pending_side = Side::inactive;
    double pending_lam = 0.0;
    for (;;) {
      if (iterations >= settings.max_iterations) return finish(iterations, Status::max_iterations);
      ++iterations;
      const Index added_before = just_added;
      just_added = -1;
      if (pending >= 0) {
        if (!step_null_space(b, pending, pending_side, pending_lam, settings))
          return finish(iterations, Status::infeasible);
        continue;
      }
      solve_multipliers();
      double alpha = 1.0;
      const Index blocking = blocking_multiplier(settings, alpha);
      if (blocking >= 0) {
        for (Index c = 0; c < q_; ++c) lam_[c] += alpha * (lam_star_[c] - lam_[c]);
        // Adding a violated constraint gives it λ* > 0 in exact arithmetic; if it is dropped
        // at once, its violation was rounding noise (ill-conditioned H, weakly active
        // constraint). Ignoring it for the rest of this solve prevents an add/drop cycle; it
        // stays within noise of feasibility.
        if (active(blocking) == added_before && blocking == q_ - 1 && lam_[blocking] == 0.0)
          ignored_[static_cast<std::size_t>(added_before)] = 1;
        remove(b, blocking);
        continue;
      }
      lam_.head(q_) = lam_star_.head(q_).cwiseMax(0.0);
      b.constraint_values(v);
      Side s = Side::inactive;
      const Index k = most_violated(settings, s);
      if (k < 0) {
        // Ignored constraints must still hold to noise level once x has moved on; otherwise
        // reconsider them (at most settings.ignored_resets times).
        if (ignored_violated(settings) && resets < settings.ignored_resets) {
          ++resets;
          std::fill(ignored_.begin(), ignored_.end(), 0);
          continue;
        }
        values_current_ = true;
        return finish(iterations, Status::optimal);
      }
      if (append(b, k, s, settings)) {
        lam_[q_ - 1] = 0.0;
        just_added = k;
      } else {
        pending = k;
        pending_side = s;
        pending_lam = 0.0;
      }
    }
  }

  /// Iteration count of the last run().
  int iterations() const { return iterations_; }

  /// Iterative refinement of the active equalities after b.primal(): the Gram entries carry
  /// the rounding of H⁻¹ (cond(H)·ε), the residual Ā_W x − b_W computed from x does not. Up to
  /// settings.refinement_steps steps G̃_W δλ = s∘(Ā_W x − b_W) bring the active constraints to
  /// working accuracy; skipped when the residual is already far below the primal tolerance
  /// (settings.refinement_threshold of it: the common case).
  template <class B>
  void refine(B& b, const Settings& settings) {
    for (int step = 0; step < settings.refinement_steps && q_ > 0; ++step) {
      double worst = 0.0;
      for (Index c = 0; c < q_; ++c) {
        const Index k = active(c);
        const double bk = bound(k, side(k));
        z_[c] = sign(side(k)) * (b.constraint_value(k) - bk);
        worst = std::max(worst, std::abs(z_[c]) / (1.0 + std::abs(bk)));
      }
      if (!(worst > settings.refinement_threshold * settings.primal_tolerance)) break;
      ldl_solve(p_);
      lam_.head(q_) += p_.head(q_);
      b.primal();
    }
  }

 private:
  void reset() {
    q_ = 0;
    cached_ = -1;
    values_current_ = false;
    iterations_ = 0;
    std::fill(side_.begin(), side_.end(), Side::inactive);
    std::fill(ignored_.begin(), ignored_.end(), 0);
  }

  Status finish(int iterations, Status status) {
    iterations_ = iterations;
    return status;
  }

  /// New LDLᵀ row of constraint k at side s into lnew_; appends it unless its pivot is
  /// (numerically) zero, i.e. k depends on the active constraints. The Gram column is kept
  /// (aligned by remove()) so that a dependent constraint re-enters without recomputing it.
  template <class B>
  bool append(B& b, Index k, Side s, const Settings& settings) {
    if (cached_ != k) {
      b.gram_column(k, gcol_, gkk_);
      cached_ = k;
    }
    const double sk = sign(s);
    for (Index c = 0; c < q_; ++c) z_[c] = sk * sign(side(active(c))) * gcol_[c];
    double pivot = gkk_;
    for (Index c = 0; c < q_; ++c) {
      z_[c] -= Lt_.col(c).head(c).dot(z_.head(c));
      lnew_[c] = z_[c] / D_[c];
      pivot -= z_[c] * lnew_[c];
    }
    // With n active constraints x is fixed: any further one is dependent, whatever rounding says.
    if (q_ >= n_ || !(pivot > settings.singular_tolerance * gkk_)) return false;
    Lt_.col(q_).head(q_) = lnew_.head(q_);
    D_[q_] = pivot;
    b.appended(q_, gcol_, gkk_);
    act_[static_cast<std::size_t>(q_)] = k;
    side_[static_cast<std::size_t>(k)] = s;
    ++q_;
    cached_ = -1;
    return true;
  }

  /// Removes the active constraint at position r and refactorises the rows after it (the
  /// leading rows of an LDLᵀ factor do not depend on later ones).
  template <class B>
  void remove(B& b, Index r) {
    side_[static_cast<std::size_t>(active(r))] = Side::inactive;
    for (Index c = r; c + 1 < q_; ++c) {
      act_[static_cast<std::size_t>(c)] = act_[static_cast<std::size_t>(c + 1)];
      lam_[c] = lam_[c + 1];
      gcol_[c] = gcol_[c + 1];  // keeps a cached Gram column aligned
    }
    b.removed(r, q_);
    --q_;
    for (Index c = r; c < q_; ++c) {
      const double sk = sign(side(active(c)));
      double pivot = b.gram(c, c);
      for (Index t = 0; t < c; ++t) {
        z_[t] = sk * sign(side(active(t))) * b.gram(t, c);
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
      const Index k = active(c);
      z_[c] = sign(side(k)) * (vu[k] - bound(k, side(k)));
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

  /// Position of the first multiplier that reaches 0 on the way from λ to λ* (step alpha), or
  /// −1 if λ* ≥ 0 within the dual tolerance.
  Index blocking_multiplier(const Settings& settings, double& alpha) const {
    double lam_max = 0.0;
    for (Index c = 0; c < q_; ++c) lam_max = std::max(lam_max, lam_star_[c]);
    const double neg_tol = -settings.dual_tolerance * (1.0 + lam_max);
    Index blocking = -1;
    for (Index c = 0; c < q_; ++c) {
      if (lam_star_[c] >= neg_tol) continue;
      const double a = lam_[c] / (lam_[c] - lam_star_[c]);  // λ + a(λ* − λ) hits 0
      if (blocking < 0 || a < alpha) {
        alpha = a;
        blocking = c;
      }
    }
    return blocking;
  }

  /// The pending constraint depends on the active ones: move λ along the null-space direction
  /// p (p_W = −L⁻ᵀl, p_pending = 1; x unchanged) until an active multiplier reaches 0, drop
  /// it and retry the pending one. False if nothing blocks: the dual is unbounded.
  template <class B>
  bool step_null_space(B& b, Index& pending, Side pending_side, double& pending_lam,
                       const Settings& settings) {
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
    if (blocking < 0) return false;
    for (Index c = 0; c < q_; ++c) lam_[c] = std::max(0.0, lam_[c] + alpha * p_[c]);
    pending_lam += alpha;
    remove(b, blocking);
    if (append(b, pending, pending_side, settings)) {
      lam_[q_ - 1] = pending_lam;
      pending = -1;
    }
    return true;
  }

  /// Most violated inactive, not ignored constraint (violation scaled by 1 + |bound|), or −1.
  Index most_violated(const Settings& settings, Side& s) const {
    Index best = -1;
    double worst = 0.0;
    for (Index k = 0; k < nc_; ++k) {
      const std::size_t ks = static_cast<std::size_t>(k);
      if (side_[ks] != Side::inactive || ignored_[ks]) continue;
      const double up = (v[k] - upper[k]) / (1.0 + std::abs(upper[k]));
      const double lo = (lower[k] - v[k]) / (1.0 + std::abs(lower[k]));
      if (up > settings.primal_tolerance && up > worst) {
        worst = up;
        best = k;
        s = Side::upper;
      }
      if (lo > settings.primal_tolerance && lo > worst) {
        worst = lo;
        best = k;
        s = Side::lower;
      }
    }
    return best;
  }

  /// Whether an ignored constraint is violated by more than ignored_violation_factor × the
  /// primal tolerance.
  bool ignored_violated(const Settings& settings) const {
    for (Index k = 0; k < nc_; ++k) {
      if (!ignored_[static_cast<std::size_t>(k)]) continue;
      const double up = (v[k] - upper[k]) / (1.0 + std::abs(upper[k]));
      const double lo = (lower[k] - v[k]) / (1.0 + std::abs(lower[k]));
      if (std::max(up, lo) > settings.ignored_violation_factor * settings.primal_tolerance)
        return true;
    }
    return false;
  }

  Index n_ = 0, nc_ = 0;
  std::vector<Side> side_;     ///< nc, side of every constraint (inactive if not in W)
  std::vector<char> ignored_;  ///< constraints whose violation proved to be rounding noise
  std::vector<Index> act_;     ///< active constraint indices, in factor order (q_ of them)
  Index q_ = 0;
  Index cached_ = -1;  ///< constraint whose Gram column is in gcol_/gkk_
  double gkk_ = 0.0;
  bool values_current_ = false;
  int iterations_ = 0;
  MatrixXd Lt_;  ///< transposed unit lower LDLᵀ factor of G̃_W: column c = row c of L
  VectorXd D_, lam_, lam_star_, p_, z_, lnew_, gcol_;
};

}  // namespace gpmpc::qp::detail
