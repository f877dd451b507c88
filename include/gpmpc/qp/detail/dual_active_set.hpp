/// \file
/// Internal: the dual active-set iteration (Goldfarb–Idnani in the DAQP form) shared by
/// dense::Solver (qp/dense/solver.hpp), sparse::Solver (qp/sparse/solver.hpp) and
/// cholmod::Solver (qp/cholmod/solver.hpp). It holds the active set W, the LDLᵀ factor of its
/// signed Gram matrix G̃_W, the multipliers λ ≥ 0 and the bounds of all constraints, and runs
/// the loop of adds and drops. The solvers differ only in where a Gram entry aⱼᵀH⁻¹aₖ and the
/// constraint values at x(λ) come from, which they supply as a backend `B` with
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
///
/// Equalities (lower = upper) are Goldfarb–Idnani's: once active, never dropped, with a
/// multiplier of either sign (the side they entered at is only a label, normalised at the end so
/// that λ ≥ 0 in the result). Otherwise every equality whose multiplier turns out negative would
/// be dropped and re-added at its other side — twice the iterations of a warm start with the
/// dynamics rows of a multiple-shooting QP, O(q²) each.
///
/// Decoupled bounds (Settings::implicit_decoupled_bounds; the backend declares them with
/// add_decoupled()): a variable x_k whose Hessian row is zero off the diagonal and that appears
/// in at most two general rows (its companions, which use no other decoupled variable), such as
/// the slack of a soft row (qp/soft_lifting.hpp). While none of its companions is in W and x_u
/// violates its bound, the bound is held *implicitly*: x_k sits at the bound with the
/// multiplier y_k = (x_u,k − b_k)/G_kk (the full-step multiplier of the bound alone), outside
/// the factor. This is exact: nothing in W couples with x_k (G_jk = 0 for every j ∈ W), so W's
/// multipliers, x elsewhere and the factor are those of W ∪ {k}, and only the values of k and
/// its companions move (by a_jk·(b_k − x_u,k)). Holding it is the full dual step of adding the
/// violated bound, so the dual objective still increases; when a companion enters W the bound
/// enters the factor first, with that multiplier, and from then on takes part in the iteration
/// like any other constraint. A cold solve with Np·ns slacks then costs a few iterations per
/// violated soft row instead of one per slack, and the factor holds only the coupled part of
/// the active set. The backends include the implicit multipliers (for_each_implicit()) in the
/// primal x and in the result's active set, but not in constraint_values().
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "gpmpc/qp/common.hpp"

namespace gpmpc::qp::detail {

/// +1 for the upper side, −1 for the lower: the signed constraint is sₖaₖ.
inline double sign(Side s) { return s == Side::upper ? 1.0 : -1.0; }

/// The Gram matrix of the active set in factor order, for a backend that cannot re-read its
/// entries from a precomputed matrix (the Riccati and CHOLMOD solvers, whose aⱼᵀH⁻¹aₖ each
/// cost a solve): gram(), appended() and removed() of the backend interface, on storage sized
/// once.
class ActiveGram {
 public:
  /// Room for `max_active` constraints. Allocates.
  void resize(Index max_active);
  double operator()(Index t, Index c) const { return g_(t, c); }
  /// aₖ entered at position q: col holds its entries with the q earlier ones, gkk = aₖᵀH⁻¹aₖ.
  void append(Index q, const VectorXd& col, double gkk);
  /// Position r of q leaves.
  void remove(Index r, Index q);

 private:
  MatrixXd g_;
};

/// Active set, factor, multipliers and iteration of the dual method (see the file comment).
class DualActiveSet {
 public:
  /// Sizes every workspace for nc constraints on n variables (at most n + 1 active: the last
  /// one only tentatively). Allocates.
  void resize(Index nc, Index n);

  VectorXd lower, upper;  ///< nc, bounds of every constraint (±∞: none), set by the solver.
  VectorXd vu;            ///< nc, Ā x_u, the constraint values at the unconstrained minimiser.
  VectorXd v;             ///< nc, Ā x(λ), written by the backend's constraint_values().

  /// Forgets the decoupled bounds (before the backend declares those of new matrices).
  void clear_decoupled();

  /// Declares the bound of variable k < n decoupled (see the file comment): gkk = G_kk =
  /// 1/H_kk, and its companions rows[0..count) (constraint indices ≥ n, count ≤ 2) with the
  /// coefficients a_jk of x_k in them. A companion that is already another one's makes neither
  /// of them decoupled. Does not allocate (capacity n from resize()).
  void add_decoupled(Index k, double gkk, const Index* rows, const double* coef, int count);

  /// Removes the declared bounds whose companions turned out to be shared (after the last
  /// add_decoupled()). Does not allocate.
  void finish_decoupled();

  /// Whether the last run() could hold bounds implicitly (some are declared and
  /// Settings::implicit_decoupled_bounds was on).
  bool uses_decoupled() const { return use_decoupled_ && !decoupled_.empty(); }

  /// Calls f(k, side, y) for every bound held implicitly at the current active set, y its
  /// signed multiplier (y > 0 at the upper side).
  template <class F>
  void for_each_implicit(F&& f) const {
    for (const DecoupledBound& d : decoupled_)
      if (implicit(d)) f(d.bound, d.violated, implicit_multiplier(d));
  }

  /// The result's active set: the factor's constraints and the bounds held implicitly, k < n
  /// as bounds and the others as rows. `out` has the sizes n and nc − n (no allocation).
  void write_active_set(ActiveSet& out) const;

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
    primal_tolerance_ = settings.primal_tolerance;
    use_decoupled_ = settings.implicit_decoupled_bounds;
    reset();
    if (bounds_inconsistent()) return Status::infeasible;
    if (warm != nullptr) {
      for (Index k = 0; k < nc_; ++k) {
        const Side s = k < n_ ? warm->bounds[static_cast<std::size_t>(k)]
                              : warm->rows[static_cast<std::size_t>(k - n_)];
        if (s == Side::inactive || !std::isfinite(bound(k, s)) || q_ >= n_) continue;
        if (k < n_ && held_by_warm_start(k, s, *warm)) continue;
        if (append(b, k, s, settings, /*enter_implicit=*/false)) lam_[q_ - 1] = 0.0;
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
      for (Index c = 0; c < q_; ++c)
        lam_[c] = is_equality(active(c)) ? lam_star_[c] : std::max(lam_star_[c], 0.0);
      b.constraint_values(v);
      hold_implicit(v);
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
  void reset();

  Status finish(int iterations, Status status);

  /// Whether constraint k is an equality (lower = upper): once active it stays active, and its
  /// multiplier is free in sign (Goldfarb–Idnani's equalities), so it is never dropped.
  bool is_equality(Index k) const { return lower[k] == upper[k]; }

  /// Every active equality with λ < 0 moves to its other side with −λ (the same constraint and
  /// signed multiplier), so that the result reads as every other active set: λ ≥ 0, y > 0 at
  /// the upper side. Flipping sₖ negates row and column k of G̃_W: in its LDLᵀ factor the
  /// entries of row and column k of L, D unchanged.
  void normalize_equality_sides();

  /// append_one() of constraint k; if k is a companion of a bound held implicitly (and
  /// enter_implicit), that bound enters the factor first, with its implicit multiplier.
  template <class B>
  bool append(B& b, Index k, Side s, const Settings& settings, bool enter_implicit = true) {
    const Index d = decoupled_index_[static_cast<std::size_t>(k)];
    if (enter_implicit && k >= n_ && d >= 0) {
      const DecoupledBound& e = decoupled_[static_cast<std::size_t>(d)];
      // If the factor is full, the row's own append fails as well and the null-space step
      // makes room; the bound enters on the retry.
      if (implicit(e) && append_one(b, e.bound, e.violated, settings))
        lam_[q_ - 1] = sign(e.violated) * implicit_multiplier(e);
    }
    return append_one(b, k, s, settings);
  }

  /// New LDLᵀ row of constraint k at side s into lnew_; appends it unless its pivot is
  /// (numerically) zero, i.e. k depends on the active constraints. The Gram column is kept
  /// (aligned by remove()) so that a dependent constraint re-enters without recomputing it.
  template <class B>
  bool append_one(B& b, Index k, Side s, const Settings& settings) {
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
  void solve_multipliers();

  /// out = G̃_W⁻¹ z_ (z_ holds the right-hand side and is overwritten).
  void ldl_solve(VectorXd& out);

  /// Position of the first multiplier of an inequality that reaches 0 on the way from λ to λ*
  /// (step alpha), or −1 if λ* ≥ 0 within the dual tolerance (equalities: any sign).
  Index blocking_multiplier(const Settings& settings, double& alpha) const;

  /// The pending constraint depends on the active ones: move λ along the null-space direction
  /// p (p_W = −L⁻ᵀl, p_pending = 1; x unchanged) until an active inequality's multiplier
  /// reaches 0, drop it and retry the pending one. False if nothing blocks: the dual is
  /// unbounded (the pending constraint depends on active equalities alone, or the iteration's
  /// inequalities cannot give way): the primal is infeasible.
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
      if (!(p_[c] < 0.0) || is_equality(active(c))) continue;
      const double a = lam_[c] / -p_[c];
      if (blocking < 0 || a < alpha) {
        alpha = a;
        blocking = c;
      }
    }
    if (blocking < 0) return false;
    for (Index c = 0; c < q_; ++c) {
      const double moved = lam_[c] + alpha * p_[c];
      lam_[c] = is_equality(active(c)) ? moved : std::max(0.0, moved);
    }
    pending_lam += alpha;
    remove(b, blocking);
    // The pending row's decoupled bound entered the factor at its first attempt; if this step
    // removed it, its multiplier reached 0 and it is not held again before the row enters.
    if (append(b, pending, pending_side, settings, /*enter_implicit=*/false)) {
      lam_[q_ - 1] = pending_lam;
      pending = -1;
    }
    return true;
  }

  /// The side of bound k that the value vk violates (as most_violated() tests), or inactive.
  Side violated_side(Index k, double vk) const {
    if ((vk - upper[k]) / (1.0 + std::abs(upper[k])) > primal_tolerance_) return Side::upper;
    if ((lower[k] - vk) / (1.0 + std::abs(lower[k])) > primal_tolerance_) return Side::lower;
    return Side::inactive;
  }

  /// A bound declared decoupled by the backend, and its companion rows.
  struct DecoupledBound {
    Index bound = -1;          ///< constraint index (< n)
    Index rows[2] = {-1, -1};  ///< companion constraint indices (≥ n), count of them
    double coef[2] = {0.0, 0.0};
    int count = 0;
    double gkk = 0.0;                ///< G_kk = 1/H_kk
    Side violated = Side::inactive;  ///< the side x_u violates (set by reset())
    bool shared = false;             ///< a companion is also another bound's
  };

  /// Whether d is held implicitly: x_u violates it, it is not in W, nor is any companion.
  bool implicit(const DecoupledBound& d) const {
    if (d.violated == Side::inactive || side(d.bound) != Side::inactive) return false;
    for (int t = 0; t < d.count; ++t)
      if (side(d.rows[t]) != Side::inactive) return false;
    return true;
  }

  /// Signed multiplier of d held implicitly: (x_u,k − b_k)/G_kk.
  double implicit_multiplier(const DecoupledBound& d) const {
    return (vu[d.bound] - bound(d.bound, d.violated)) / d.gkk;
  }

  /// v (the backend's values at x(λ) of W) with the implicit bounds at their bound: the bound's
  /// value and its companions' move by a_jk·(b_k − x_u,k).
  void hold_implicit(VectorXd& values) const;

  /// Whether the warm start's bound k at side s is left to be held implicitly: x_u violates it
  /// at that side and no companion is in the warm start.
  bool held_by_warm_start(Index k, Side s, const ActiveSet& warm) const;

  /// By how much a constraint value passes `bound` (`excess` = its signed distance beyond it),
  /// relative to 1 + |bound|; −∞ for an infinite bound, which no finite value passes.
  static double scaled_excess(double excess, double bound) {
    return std::isfinite(bound) ? excess / (1.0 + std::abs(bound))
                                : -std::numeric_limits<double>::infinity();
  }

  /// Most violated inactive, not ignored constraint (violation scaled by 1 + |bound|), or −1.
  Index most_violated(const Settings& settings, Side& s) const;

  /// Whether an ignored constraint is violated by more than ignored_violation_factor × the
  /// primal tolerance.
  bool ignored_violated(const Settings& settings) const;

  Index n_ = 0, nc_ = 0;
  double primal_tolerance_ = 0.0;  ///< of the current run()
  bool use_decoupled_ = false;     ///< Settings::implicit_decoupled_bounds of the current run()
  std::vector<DecoupledBound> decoupled_;
  std::vector<Index> decoupled_index_;  ///< nc: the decoupled entry of a bound or companion, or −1
  std::vector<Side> side_;              ///< nc, side of every constraint (inactive if not in W)
  std::vector<char> ignored_;           ///< constraints whose violation proved to be rounding noise
  std::vector<Index> act_;              ///< active constraint indices, in factor order (q_ of them)
  Index q_ = 0;
  Index cached_ = -1;  ///< constraint whose Gram column is in gcol_/gkk_
  double gkk_ = 0.0;
  bool values_current_ = false;
  int iterations_ = 0;
  MatrixXd Lt_;  ///< transposed unit lower LDLᵀ factor of G̃_W: column c = row c of L
  VectorXd D_, lam_, lam_star_, p_, z_, lnew_, gcol_;
};

}  // namespace gpmpc::qp::detail
