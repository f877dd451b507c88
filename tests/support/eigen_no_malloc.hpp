/// \file
/// Makes every Eigen heap allocation inside a region guarded by
/// Eigen::internal::set_is_malloc_allowed(false) abort the test, in Release builds too:
/// EIGEN_RUNTIME_NO_MALLOC turns such allocations into eigen_assert failures, and eigen_assert
/// is made active (and reporting) here. Include it before every Eigen header, i.e. first.
#pragma once

#ifdef EIGEN_WORLD_VERSION
#error "support/eigen_no_malloc.hpp must be included before any Eigen header"
#endif

#include <cstdio>
#include <cstdlib>

namespace gpmpc::test {
[[noreturn]] inline void eigen_assert_failed(const char* what, const char* file, int line) {
  std::fprintf(stderr, "eigen_assert failed: %s at %s:%d\n", what, file, line);
  std::abort();
}
}  // namespace gpmpc::test

#define EIGEN_RUNTIME_NO_MALLOC
#define eigen_assert(x)                                                   \
  do {                                                                    \
    if (!(x)) ::gpmpc::test::eigen_assert_failed(#x, __FILE__, __LINE__); \
  } while (false)
