// Counts heap allocations made through operator new (any form) in the program that links the
// tomo_alloc_counter object library (the tests and the tomo tool, which report allocations
// per frame). The real-time library itself never replaces the allocator.
#pragma once

#include <cstddef>

namespace tomo {
std::size_t allocation_count() noexcept;
}  // namespace tomo
