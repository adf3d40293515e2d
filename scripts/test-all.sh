#!/usr/bin/env bash
# Every test hilbench has: format and lint gates, the workspace's unit and
# whole-bench tests (python-can, cantools and the python mcap reader as outside
# peers), short fuzz runs of every parser, and the kernel-vcan test inside a qemu guest.
# Installs what it needs first (scripts/setup.sh). Takes ~15-25 min on 2 cores.
set -euo pipefail
export OPENBLAS_NUM_THREADS=1  # clarabel's small SDP cones: BLAS threads only contend
cd "$(dirname "$0")/.."
t0=$(date +%s)
step() { echo; echo "=== $* ($(( $(date +%s) - t0 )) s)"; }
step setup
scripts/setup.sh
step "cargo fmt --check"
cargo fmt --all -- --check
step "cargo clippy -D warnings"
cargo clippy --workspace --all-targets -q -- -D warnings
step "one-node Slurm cluster for the Slurm executor's tests (tests/slurm/cluster.sh; docs/slurm.md)"
if [ "$(id -u)" -eq 0 ]; then
  eval "$(tests/slurm/cluster.sh up)"   # exports SLURM_CONF
  export HILBENCH_SLURM=1
  trap 'tests/slurm/cluster.sh down || true' EXIT
else
  echo "not root: no Slurm cluster; the Slurm tests skip (they say so)"
fi
step "cargo test (workspace, release: the whole-bench tests time real 1 kHz runs)"
# One test at a time: whole-bench tests run real 1 kHz processes, and the
# transports' timing tests measure wall-clock latency, on the 2 cores.
cargo test --release --workspace -q -- --test-threads=1
step "short fuzz runs (cargo-fuzz, 20 s per target; docs/security.md)"
FUZZ_SECONDS="${FUZZ_SECONDS:-20}" FUZZ_TOOLCHAIN=stable scripts/fuzz-short.sh
step "kernel vcan in a qemu guest"
tests/vcan-guest/run.sh
step "all tests passed"
