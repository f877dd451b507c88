/// \file
/// Types shared by every QP solver of gpmpc (dense and sparse): the exit status, the
/// side at which a constraint is active, the active set used for warm starts, and the settings.
/// A solver implements the same small interface: set up with a problem (allocates, validates,
/// throws on malformed data), update and `solve()` or `solve(warm_start)` returning a Status
/// without allocating or throwing, `result()`.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "gpmpc/fwd.hpp"

namespace gpmpc::qp {

/// Exit flag of a QP solve (DAQP/qpOASES style: every solve returns one).
enum class Status {
  optimal,         ///< KKT conditions hold to the settings' tolerances.
  infeasible,      ///< The constraints admit no point (dual unbounded ray, or lower > upper).
  max_iterations,  ///< Iteration limit reached; the result holds the last (dual-feasible) iterate.
  not_set_up,      ///< solve() called before setup().
  /// The Hessian is not positive definite (dense: H; sparse: a Riccati pivot R + BᵀPB, i.e.
  /// the condensed Hessian), within Settings::definite_tolerance. Not solved; the solver stays
  /// set up and takes the next update.
  not_convex,
  /// The data of the last update (or the warm-start active set of this solve) do not fit the
  /// structure of setup() (sizes, stage rows, finite state bounds) or hold a NaN (or an
  /// infinite entry outside the bounds; for CondensingSolver also condensed data that
  /// overflowed). Not solved; the solver keeps the data it had and takes the next update
  /// (refused matrices stay refused until new matrices are taken).
  invalid_data,
};

/// The enumerator's name, e.g. "not_convex" (as every status's to_string()).
const char* to_string(Status s);

/// What changed since the last setup/update, given to every solver's update(qp, Change).
enum class Change {
  /// Only the vectors: linear costs, bounds, constant (stage form: also x₀ and c). The cheap
  /// path (LPV-EM with constant A, B).
  vectors,
  /// Also the matrices (dense: H, A; stage form: A, B, Q, R, S, D, E), same sizes.
  all,
};

/// Which side of a two-sided constraint `lower ≤ aᵀx ≤ upper` holds with equality in the
/// active set. An equality row (lower == upper) is active at one side: the sign of its
/// multiplier tells which.
enum class Side : std::int8_t { inactive = 0, lower = -1, upper = 1 };

/// Active set of a problem with n box-bounded variables and m general rows: bounds[k] is the
/// side of the bound on variable k (size n), rows[i] the side of general row i (size m).
/// Returned in every result and accepted as a warm start.
struct ActiveSet {
  std::vector<Side> bounds;  ///< size n
  std::vector<Side> rows;    ///< size m

  /// Number of active entries (bounds and rows).
  Index size() const;
};

/// Solver settings. The tolerances are relative to the scale of the quantity they test, so a
/// problem and its scaled copy take the same decisions.
struct Settings {
  /// Iteration limit (one iteration = one active-set change or one step).
  int max_iterations = 1000;
  /// A constraint is violated (and added) if it exceeds its bound by more than
  /// primal_tolerance · (1 + |bound|).
  double primal_tolerance = 1e-9;
  /// A tentative multiplier λ* ≥ −dual_tolerance · (1 + max λ) counts as non-negative: the
  /// zero multipliers of degenerate active constraints then do not cause pointless drops.
  double dual_tolerance = 1e-12;
  /// Adding constraint k is singular (k linearly dependent on the active rows) if its pivot
  /// in the LDLᵀ factor of the active Gram matrix is below singular_tolerance · G_kk.
  double singular_tolerance = 1e-10;
  /// The Hessian (dense: H; sparse: every Riccati pivot R + BᵀPB) counts as positive definite
  /// if its Cholesky factor exists and its smallest pivot exceeds definite_tolerance ·
  /// sqrt(largest diagonal entry): below that cond ≳ 1/definite_tolerance², and the solves
  /// would be rounding noise. Otherwise solve() returns Status::not_convex.
  double definite_tolerance = 1e-8;
  /// A constraint that was added and dropped at once with a zero multiplier (its violation was
  /// rounding noise) is ignored for the rest of the solve, which prevents an add/drop cycle.
  /// When no other constraint is violated, the ignored ones are all reconsidered if one of
  /// them is violated by more than ignored_violation_factor · primal_tolerance (relative, as
  /// primal_tolerance), at most ignored_resets times per solve.
  int ignored_resets = 3;
  double ignored_violation_factor = 100.0;  ///< See ignored_resets.
  /// Iterative refinement of the active equalities after the iteration (the Gram entries
  /// carry the rounding of H⁻¹): at most refinement_steps steps, each skipped once the largest
  /// relative residual of the active constraints is at most refinement_threshold ·
  /// primal_tolerance.
  int refinement_steps = 2;
  double refinement_threshold = 1e-3;  ///< See refinement_steps.
  /// Hold the bounds of decoupled variables outside the active-set factor while none of the
  /// rows using them is active (qp/detail/dual_active_set.hpp): a variable whose Hessian row is
  /// zero off the diagonal and that at most two general rows use (which use no other such
  /// variable), e.g. the slack of a soft row. Exact (the same solution); a cold solve then takes
  /// one active-set change per active row instead of one per slack as well. CondensingSolver
  /// and RiccatiSolver turn it on for the lifted problem of soft rows (qp/soft_lifting.hpp);
  /// off otherwise, so that the iteration on other problems stays the plain dual method.
  bool implicit_decoupled_bounds = false;
};

/// +∞, the bound of an unbounded side.
inline constexpr double infinity = std::numeric_limits<double>::infinity();

}  // namespace gpmpc::qp
