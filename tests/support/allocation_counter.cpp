// Replaces the global allocation functions of a test executable so that tests can assert
// that real-time code paths do not allocate (see allocation_counter.hpp). Link this file into a
// test only through the gpmpc_allocation_counter library.
#include "support/allocation_counter.hpp"

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <new>

// Allocation counter for the no-allocation test. Eigen allocates with std::malloc, the standard
// library with operator new: count both. malloc is interposed through glibc's __libc_* entry
// points except under AddressSanitizer or ThreadSanitizer, which own malloc (there only
// operator new is counted).
namespace {
std::atomic<bool> g_count_allocations{false};
std::atomic<long> g_allocations{0};
void note_allocation() {
  if (g_count_allocations.load(std::memory_order_relaxed)) ++g_allocations;
}
}  // namespace

#if defined(__GLIBC__) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
#define GPMPC_TEST_COUNTS_MALLOC 1
extern "C" {
void* __libc_malloc(std::size_t);
void __libc_free(void*);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void* __libc_valloc(std::size_t);
void* __libc_pvalloc(std::size_t);
void* malloc(std::size_t n) noexcept {
  note_allocation();
  return __libc_malloc(n);
}
void free(void* p) noexcept { __libc_free(p); }
void* calloc(std::size_t a, std::size_t b) noexcept {
  note_allocation();
  return __libc_calloc(a, b);
}
void* realloc(void* p, std::size_t n) noexcept {
  note_allocation();
  return __libc_realloc(p, n);
}
void* memalign(std::size_t a, std::size_t n) noexcept {
  note_allocation();
  return __libc_memalign(a, n);
}
void* aligned_alloc(std::size_t a, std::size_t n) noexcept {
  note_allocation();
  return __libc_memalign(a, n);
}
int posix_memalign(void** p, std::size_t a, std::size_t n) noexcept {
  note_allocation();
  void* r = __libc_memalign(a, n);
  if (!r) return ENOMEM;
  *p = r;
  return 0;
}
void* valloc(std::size_t n) noexcept {
  note_allocation();
  return __libc_valloc(n);
}
void* pvalloc(std::size_t n) noexcept {
  note_allocation();
  return __libc_pvalloc(n);
}
}
#else
#define GPMPC_TEST_COUNTS_MALLOC 0
#endif

// GCC (-O2 and up) inlines these replacements and then flags free() on memory from operator
// new as mismatched, though our operator new returns malloc'ed memory: a false positive.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  note_allocation();
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  note_allocation();
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  note_allocation();
  return std::malloc(n ? n : 1);
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
  note_allocation();
  return std::malloc(n ? n : 1);
}
void* operator new(std::size_t n, std::align_val_t a) {
  note_allocation();
  void* p = nullptr;
  if (posix_memalign(&p, static_cast<std::size_t>(a), n ? n : 1) != 0) throw std::bad_alloc();
  return p;
}
void* operator new[](std::size_t n, std::align_val_t a) { return operator new(n, a); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace gpmpc::test {
void start_counting_allocations() {
  g_allocations = 0;
  g_count_allocations = true;
}
long stop_counting_allocations() {
  g_count_allocations = false;
  return g_allocations.load();
}
bool allocation_counter_sees_malloc() { return GPMPC_TEST_COUNTS_MALLOC != 0; }
}  // namespace gpmpc::test
