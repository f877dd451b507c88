/// \file
/// What a sparse (CHOLMOD) QP solve returns: the dense solver's result, since both solve the
/// same problem shape (x, objective, iterations, signed multipliers, active set).
#pragma once

#include "gpmpc/qp/dense/results.hpp"

namespace gpmpc::qp::cholmod {

/// Result of cholmod::Solver::solve(), of the shape and sign convention of dense::Result:
/// H x + f + Aᵀ y_rows + y_bounds = 0, y > 0 at an active upper side, y < 0 at a lower one.
using Result = dense::Result;

}  // namespace gpmpc::qp::cholmod
