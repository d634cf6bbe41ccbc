// Counts heap allocations made through operator new (any form) in the program that links the
// tomo_alloc_counter object library (the tests and the tomo tool, which report allocations
// per frame). The real-time library itself never replaces the allocator.
#pragma once

#include <cstddef>

namespace tomo {
// Allocations since the start, by every thread.
std::size_t allocation_count() noexcept;
// Allocations since the start by the calling thread (a real-time thread's, with another
// thread building updates beside it).
std::size_t thread_allocation_count() noexcept;
}  // namespace tomo
