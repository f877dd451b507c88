/// \file
/// Counting heap allocations in tests: Eigen allocates with std::malloc, the standard library
/// with operator new, and both are counted (malloc except under AddressSanitizer or
/// ThreadSanitizer, which own it). Link the test with the `gpmpc_allocation_counter` library.
#pragma once

namespace gpmpc::test {

void start_counting_allocations();
/// The number of allocations since start_counting_allocations().
long stop_counting_allocations();
/// Whether malloc itself is counted (false under AddressSanitizer or ThreadSanitizer: then
/// only operator new).
bool allocation_counter_sees_malloc();

/// The number of heap allocations made while `f()` runs.
template <typename F>
long allocations_during(F&& f) {
  start_counting_allocations();
  f();
  return stop_counting_allocations();
}

}  // namespace gpmpc::test
