#!/usr/bin/env bash
# The tests of the engine's threads under ThreadSanitizer (the `tsan` preset): the estimator
# thread beside the reconstructor (its ring, its published estimates, its failures), the
# C interface's estimator and concurrent updates, and the reconstructor's updates from another
# thread. OpenMP runs on one thread here (OMP_NUM_THREADS=1): libgomp is not instrumented, and
# its barriers would read as races; the threads under test are std::threads. Any report fails.
# About 3 minutes on 2 cores, most of it the build (CI runs it: .ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cmake --preset tsan ${TOMO_WERROR:+-DTOMO_WERROR=$TOMO_WERROR} >/dev/null
cmake --build --preset tsan -j2 --target online_test c_api_test reconstructor_test
export OMP_NUM_THREADS=1 TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1"
bin=build/tsan/bin
"$bin/online_test"
"$bin/c_api_test" --gtest_filter='CApi.ConcurrentUpdatesAreAllApplied:CApi.EstimatorThread*:CApi.RealTimeCallsAllocateNothingWithTheEstimatorRunning'
"$bin/reconstructor_test" --gtest_filter='Reconstructor.UpdatesTakeEffectAtTheNextFrame'
echo "test_tsan: no report"
