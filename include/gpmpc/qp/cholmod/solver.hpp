/// \file
/// Dual active-set solver for general sparse QPs (qp/cholmod/model.hpp): the iteration of the
/// dense and Riccati solvers (qp/detail/dual_active_set.hpp) with H factorised once by CHOLMOD
/// (SuiteSparse's sparse LDLᵀ, with the fill-reducing ordering CHOLMOD chooses, AMD or METIS).
///
/// Problem: min ½xᵀHx + fᵀx s.t. lower ≤ A x ≤ upper, lb ≤ x ≤ ub, H ≻ 0 sparse, A sparse
/// (equality rows as lower = upper). What the dual iteration needs, in CHOLMOD terms:
///  - x_u = −H⁻¹f: one solve with the factor per update of the vectors;
///  - the Gram column of a constraint k entering the active set: w = H⁻¹aₖ by one solve, then
///    aⱼᵀw for the q active constraints, O(nnz(L) + Σ nnz(aⱼ));
///  - the constraint values at x(λ) = −H⁻¹(f + Āᵀy): one solve and one product with A.
/// A solve costs O(nnz(L)), L the factor of the permuted H.
/// Nothing of size (n + m)² is formed (the dense solver's Gram matrix), but the active set's own
/// Gram matrix and its LDLᵀ factor (at most n + 1 constraints) take 2·(n + 1)² doubles from
/// setup on, and adding the q-th active constraint costs O(q²): the solver suits problems with
/// up to a few thousand variables. Equality rows
/// are active constraints like any other: each costs one iteration of a cold solve (a warm
/// start with them active skips those) and O(q²) in the LDLᵀ factor.
///
/// The solver is compiled into the library gpmpc::cholmod (CMake option GPMPC_WITH_CHOLMOD):
/// this header needs no SuiteSparse headers.
#pragma once

#include <memory>

#include "gpmpc/qp/cholmod/model.hpp"
#include "gpmpc/qp/cholmod/results.hpp"
#include "gpmpc/qp/common.hpp"

namespace gpmpc::qp::cholmod {

/// CHOLMOD-based dual active-set solver, with the calls of dense::Solver. setup() allocates,
/// analyses the sparsity of H and factorises it; update() and solve() never throw after setup:
/// data they cannot take come back as the status of the next solve (invalid_data, not_convex).
///
/// What allocates after setup: solve(), solve(warm) and update(Change::vectors) do not — they
/// call no CHOLMOD function: the solves with H are the solver's own forward and backward sweeps
/// over CHOLMOD's simplicial LDLᵀ factor, in workspaces sized by setup() (CHOLMOD's own solves
/// allocate on every call). update(Change::all) copies the new values into the storage of
/// setup() and refactorises with cholmod_factorize() on the symbolic analysis of setup(), which
/// allocates inside CHOLMOD (8 blocks per factorisation: the permuted copy of H and its
/// workspace); it is for matrices that change now and then, not every real-time step.
///
/// Constraint indices inside the solver: k ∈ [0, n) is the bound on x_k, k ∈ [n, n + m) the
/// general row k − n, as in dense::Solver.
class Solver {
 public:
  Solver();
  /// Same as setup(qp, settings).
  explicit Solver(const Qp& qp, const Settings& settings = {});
  ~Solver();
  Solver(Solver&&) noexcept;             ///< Moves the solver (the moved-from one is empty).
  Solver& operator=(Solver&&) noexcept;  ///< Moves the solver (the moved-from one is empty).

  /// Validates and copies the problem, orders and factorises H (CHOLMOD's analysis and
  /// factorisation) and sizes every workspace for n variables, m rows. An H that is not positive
  /// definite is not an error here: solve() returns not_convex until an update brings one.
  /// \throws std::invalid_argument for bad sizes, NaN or an asymmetric H;
  ///         std::runtime_error if CHOLMOD fails (out of memory).
  void setup(const Qp& qp, const Settings& settings = {});

  /// Takes new data of the sizes of setup(). Never throws (after setup); the solver keeps its
  /// own copy of what it takes.
  ///  - Change::vectors: f, lower, upper, lb, ub and constant; H and A must be those last taken
  ///    (not checked). One CHOLMOD solve and one product with A; does not allocate.
  ///  - Change::all: also the values of H and A, which must have the sparsity pattern (the
  ///    stored entries) of setup(); H is refactorised numerically. Allocates inside CHOLMOD.
  /// Data of other sizes or patterns, with a NaN or an asymmetric H are not taken: the solves
  /// return invalid_data until an update is taken (a Change::all one if the refused update was
  /// Change::all). An H that is not positive definite is taken (the solves return not_convex).
  /// \throws std::logic_error before setup().
  void update(const Qp& qp, Change what);

  /// Cold solve from the empty active set. Does not allocate.
  Status solve();
  /// Warm solve starting from `warm` (e.g. the previous result's active set), as
  /// dense::Solver::solve(warm). Does not allocate. Sizes other than n and m give invalid_data.
  Status solve(const ActiveSet& warm);

  /// Result of the last solve.
  const Result& result() const;
  /// The settings of setup() or set_settings().
  const Settings& settings() const;
  /// Changes the settings without a new setup.
  void set_settings(const Settings& s);
  Index n() const;  ///< Number of variables of setup().
  Index m() const;  ///< Number of general rows of setup().

 private:
  class Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gpmpc::qp::cholmod
