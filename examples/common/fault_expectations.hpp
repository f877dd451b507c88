/// \file
/// The GoogleTest expectations every fault-injection loop of the examples shares (test
/// support; fault_injection.hpp has the schedule, the audit and the counts).
#pragma once

#include <gtest/gtest.h>

#include "common/fault_injection.hpp"

namespace gpmpc::examples::fault {

/// A loop of `steps` under faults: it ran to the end, every input finite and inside the box
/// (the controller's and the applied one), nothing thrown, every fault step that must fail
/// reported, every fault recovered from within the window.
inline void expect_clean(const Counts& n, Index steps) {
  EXPECT_TRUE(n.completed);
  EXPECT_EQ(n.steps, steps);
  EXPECT_EQ(n.nan_inputs, 0);
  EXPECT_EQ(n.bound_violations, 0);
  EXPECT_EQ(n.applied_bound_violations, 0);
  EXPECT_EQ(n.crashes, 0);
  EXPECT_EQ(n.faults_not_reported, 0);
  EXPECT_EQ(n.not_recovered, 0);
}

}  // namespace gpmpc::examples::fault
