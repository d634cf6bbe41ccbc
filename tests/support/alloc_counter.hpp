// Counts heap allocations made through operator new (any form) in this test program.
// Link tests/support/alloc_counter.cpp into the test that uses it.
#pragma once

#include <cstddef>

namespace tomo::test {
std::size_t allocation_count() noexcept;
}  // namespace tomo::test
