"""Benchmarks (not tests): run through tools/bench_*; they print figures, never assert times."""
