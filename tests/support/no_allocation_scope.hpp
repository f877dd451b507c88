/// \file
/// A region of a test in which nothing may allocate: Eigen's heap allocations abort (in code
/// compiled into the test, support/eigen_no_malloc.hpp) and every allocation is counted
/// (support/allocation_counter.hpp, also in the compiled libgpmpc). Include
/// support/eigen_no_malloc.hpp first in the test and link it with gpmpc_allocation_counter.
#pragma once

#ifndef EIGEN_RUNTIME_NO_MALLOC
#error "include support/eigen_no_malloc.hpp before any Eigen header"
#endif

#include <Eigen/Core>

#include "support/allocation_counter.hpp"

namespace gpmpc::test {

/// Forbids Eigen heap allocation and counts every allocation from construction to stop().
class NoAllocationScope {
 public:
  NoAllocationScope() {
    Eigen::internal::set_is_malloc_allowed(false);
    start_counting_allocations();
  }
  ~NoAllocationScope() { stop(); }
  NoAllocationScope(const NoAllocationScope&) = delete;
  NoAllocationScope& operator=(const NoAllocationScope&) = delete;
  /// Ends the region; the number of allocations made in it.
  long stop() {
    if (running_) {
      count_ = stop_counting_allocations();
      Eigen::internal::set_is_malloc_allowed(true);
      running_ = false;
    }
    return count_;
  }

 private:
  bool running_ = true;
  long count_ = 0;
};

}  // namespace gpmpc::test
