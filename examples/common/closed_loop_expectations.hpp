/// \file
/// GoogleTest expectations the examples' closed-loop tests share (test support).
#pragma once

#include <gtest/gtest.h>

#include "gpmpc/sim/closed_loop.hpp"

namespace gpmpc::examples {

/// An LPV loop of `steps` against its NL reference's loop on the same plant: it ran to the end,
/// never fell back, converged on at least 99 % of its steps, and its largest tracking error is
/// within 10 % of the reference's, whose own loop did not fall back either.
inline void expect_converges_and_tracks_like(const ClosedLoopMetrics& lpv,
                                             const ClosedLoopMetrics& reference, Index steps) {
  EXPECT_EQ(reference.controller_failures, 0);
  EXPECT_EQ(lpv.steps, steps);
  EXPECT_EQ(lpv.controller_failures, 0);
  EXPECT_LE(double(lpv.not_converged_steps), 0.01 * double(steps));
  EXPECT_LE(lpv.tracking_error_max, 1.1 * reference.tracking_error_max);
}

}  // namespace gpmpc::examples
