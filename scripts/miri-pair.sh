#!/usr/bin/env bash
# The two-core fork-join (`pair/`, the crate's only unsafe code besides the gemm kernels)
# under Miri: its tests (both halves, nested and concurrent joins from several threads, a
# panic in either half) checked for undefined behaviour, data races and Stacked Borrows.
#
#   scripts/miri-pair.sh            # needs a nightly toolchain with the miri component:
#                                   #   rustup toolchain install nightly --component miri rust-src
#
# The partner thread runs for the life of the process by design, so Miri's check that every
# thread has ended at exit is off (-Zmiri-ignore-leaks). About two minutes on two cores.
set -euo pipefail
cd "$(dirname "$0")/.."
MIRIFLAGS="${MIRIFLAGS:-} -Zmiri-ignore-leaks" cargo +nightly miri test -p eftb-pair "$@"
