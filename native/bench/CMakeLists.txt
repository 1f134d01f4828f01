# Google Benchmark micro-benchmarks of the engine's inner operations: one deposit, the masked
# re-initialization after a full buffer, a closest-point projection, package steps, the deposit-site test.
# Built by default (SNOWBUILD_BENCHMARKS) so they cannot rot; ctest only checks that they run, never how
# fast (timings: python3 bench/microbench.py, or scripts/bench.sh).
find_package(benchmark REQUIRED)

add_executable(snow_micro_bench bench_inner.cc)
# The inner operations are internal (snow::_internal, declared in engine/src); the test meshes are shared.
target_include_directories(snow_micro_bench PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/../engine/src"
                                                    "${CMAKE_CURRENT_SOURCE_DIR}/../tests")
target_link_libraries(snow_micro_bench PRIVATE snowengine benchmark::benchmark)
target_compile_options(snow_micro_bench PRIVATE -Wall -Wextra)
set_target_properties(snow_micro_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/native/bench")

# Smoke test: every benchmark runs (and passes its own untimed sanity checks) in a few seconds.
add_test(NAME micro_benchmarks_run
         COMMAND snow_micro_bench --benchmark_min_time=0.01 --benchmark_color=false)
set_tests_properties(micro_benchmarks_run PROPERTIES TIMEOUT 120 LABELS benchmark
                     FAIL_REGULAR_EXPRESSION "ERROR OCCURRED")
