/// \file
/// Solver-independent checks of QP solutions for the QP tests (qp_test.cpp, qp_sparse_test.cpp):
/// the KKT conditions of a dense (condensed) QP at a primal–dual pair.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "gpmpc/qp/dense/model.hpp"

namespace gpmpc::test {

/// ‖v‖∞ (0 for an empty vector).
inline double inf_norm(const VectorXd& v) { return v.size() == 0 ? 0.0 : v.cwiseAbs().maxCoeff(); }

/// KKT conditions of a dense QP at (x, y), relative tolerance tol:
/// stationarity Hx + f + Aᵀy_rows + y_bounds = 0, primal feasibility, dual sign (y > 0 only at
/// the upper side, y < 0 only at the lower side) and complementarity.
inline ::testing::AssertionResult kkt_holds(const qp::dense::Qp& qp, const VectorXd& x,
                                            const VectorXd& y_bounds, const VectorXd& y_rows,
                                            double tol) {
  std::ostringstream err;
  const VectorXd Hx = qp.H * x, Aty = qp.A.transpose() * y_rows;
  const VectorXd grad = Hx + qp.f + Aty + y_bounds;
  const double scale =
      1.0 + std::max({inf_norm(Hx), inf_norm(qp.f), inf_norm(Aty), inf_norm(y_bounds)});
  if (inf_norm(grad) > tol * scale)
    err << "stationarity residual " << inf_norm(grad) << " (scale " << scale << "); ";
  const double yscale = 1.0 + std::max(inf_norm(y_bounds), inf_norm(y_rows));
  auto check = [&](const char* what, Index i, double v, double lo, double up, double y) {
    const double tl = tol * (1.0 + std::abs(lo)), tu = tol * (1.0 + std::abs(up));
    if (v < lo - tl || v > up + tu)
      err << what << " " << i << " infeasible: " << lo << " <= " << v << " <= " << up << "; ";
    if (y > tol * yscale && !(std::abs(v - up) <= tu))
      err << what << " " << i << " has y = " << y << " > 0 but is not at its upper bound (gap "
          << up - v << "); ";
    if (y < -tol * yscale && !(std::abs(v - lo) <= tl))
      err << what << " " << i << " has y = " << y << " < 0 but is not at its lower bound (gap "
          << v - lo << "); ";
  };
  const VectorXd Ax = qp.A * x;
  for (Index i = 0; i < qp.n(); ++i) check("bound", i, x[i], qp.lb[i], qp.ub[i], y_bounds[i]);
  for (Index i = 0; i < qp.m(); ++i) check("row", i, Ax[i], qp.lower[i], qp.upper[i], y_rows[i]);
  if (err.str().empty()) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << err.str();
}

}  // namespace gpmpc::test
