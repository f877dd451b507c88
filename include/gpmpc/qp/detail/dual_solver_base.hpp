/// \file
/// Internal: what dense::Solver, sparse::Solver and cholmod::Solver keep and do alike, whatever
/// their products with H⁻¹: the settings, whether the last data offered were taken, the state
/// of the dual iteration (qp/detail/dual_active_set.hpp) and the result, with the checks before
/// a solve and the part of its tail that fills the result's status, iteration count, active set
/// and multipliers.
#pragma once

#include <cstddef>

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/detail/dual_active_set.hpp"

namespace gpmpc::qp::detail {

/// The shared state and solve tail of a dual active-set solver whose `Result` has `status`,
/// `iterations`, `y_bounds`, `y_rows` and `active` (dense::Result, sparse::Result). A solver
/// derives from it and is the backend of its iteration.
template <class Result>
class DualSolverBase {
 protected:
  /// Sizes the result's multipliers (zero) and active set (empty) for `bounds` bounds and
  /// `rows` general rows; the sizes a warm start must have. Allocates.
  void size_result(Index bounds, Index rows) {
    result_.y_bounds.setZero(bounds);
    result_.y_rows.setZero(rows);
    result_.active.bounds.assign(static_cast<std::size_t>(bounds), Side::inactive);
    result_.active.rows.assign(static_cast<std::size_t>(rows), Side::inactive);
  }

  /// A solve from `warm` (nullptr: cold) with `backend`, the solver itself: the functions of
  /// the backend interface (qp/detail/dual_active_set.hpp) and finish(), which completes the
  /// result after the status, iteration count and active set are written. Refuses without
  /// iterating before setup, with data that were not taken, a Hessian that is not positive
  /// definite or a warm start of other sizes than the result's. Does not allocate.
  template <class Backend>
  Status run(Backend& backend, const ActiveSet* warm) {
    if (warm != nullptr && (warm->bounds.size() != result_.active.bounds.size() ||
                            warm->rows.size() != result_.active.rows.size()))
      return refuse(is_set_up_ ? Status::invalid_data : Status::not_set_up);
    if (!is_set_up_) return refuse(Status::not_set_up);
    if (!matrices_valid_ || !vectors_valid_) return refuse(Status::invalid_data);
    if (!convex_) return refuse(Status::not_convex);
    const Status status = das_.run(backend, warm, settings_);
    result_.status = status;
    result_.iterations = das_.iterations();
    das_.write_active_set(result_.active);
    backend.finish();
    return status;
  }

  /// A solve that did not run: the result keeps its values, with `status` and no iteration.
  Status refuse(Status status) {
    result_.status = status;
    result_.iterations = 0;
    return status;
  }

  /// The result's multipliers at the current λ: the signed multipliers of the active set and of
  /// the bounds held implicitly, zero elsewhere (constraints below y_bounds.size() are bounds).
  void write_multipliers() {
    Result& r = result_;
    const Index bounds = r.y_bounds.size();
    r.y_bounds.setZero();
    r.y_rows.setZero();
    for (Index c = 0; c < das_.size(); ++c) {
      const Index k = das_.active(c);
      (k < bounds ? r.y_bounds[k] : r.y_rows[k - bounds]) = das_.signed_multiplier(c);
    }
    das_.for_each_implicit([&r](Index k, Side, double y) { r.y_bounds[k] = y; });
  }

  Settings settings_;
  bool is_set_up_ = false;
  // Whether the last matrices and the last vectors offered were taken: refused matrices stay
  // refused (the vectors were meant for them) until a Change::all update is taken.
  bool matrices_valid_ = true, vectors_valid_ = true;
  bool convex_ = true;  ///< the Hessian is positive definite: its factorisation holds
  DualActiveSet das_;   ///< bounds of every constraint, active set, iteration
  Result result_;
};

}  // namespace gpmpc::qp::detail
