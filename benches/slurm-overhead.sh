#!/usr/bin/env bash
# Scheduling overhead per sweep point on Slurm against the same points run
# locally, and a projection of a campaign's time on N nodes (docs/slurm.md).
#
#   eval "$(tests/slurm/cluster.sh up)"          # or any cluster: SLURM_CONF / /etc/slurm
#   benches/slurm-overhead.sh [SWEEP] [--set K=V]…   # default: fin-servo-gains
#
# Measures, on the cluster's first node's CPU count c:
#   T_local  `bench sweep SWEEP --executor local --jobs c` (wall time)
#   T_slurm  `bench sweep SWEEP --executor slurm` (wall time, submission to merge)
#   L        one no-op task (`sbatch --wrap=true`), submission to final state: fixed latency
#   T_noop   a P-task no-op array: Slurm's own cost per task, o0 = (T_noop - L) * c / P
# and prints t_p = T_local * c / P (core-seconds a point takes), the overhead per
# point o = (T_slurm - T_local) * c / P, the ratio T_slurm / T_local, and the
# projection for CAMPAIGN points (default 200) on N nodes of c cores:
#   T(N) = L + ceil(CAMPAIGN / (N c)) * (t_p + o)
# (points independent and alike, nodes like this one, scheduler throughput not the
# limit: o was measured with c tasks at a time, not N c). On the test cluster
# slurmctld refills freed CPUs on its 1 s background tick, so o is the round-up of
# a point's time to the next second: large for sub-second points, nil for long ones.
# T_local and T_slurm are medians of REPEAT (3) alternating runs. BENCH (default
# target/release/bench or $CARGO_TARGET_DIR/release/bench), NODES ("1 4 16 64"),
# CAMPAIGN (200), REPEAT override.
set -euo pipefail
cd "$(dirname "$0")/.."
BENCH="${BENCH:-${CARGO_TARGET_DIR:-target}/release/bench}"
[ -x "$BENCH" ] || { echo "no bench binary at $BENCH (cargo build --release -p bench)" >&2; exit 2; }
SWEEP="${1:-fin-servo-gains}"
[ $# -gt 0 ] && shift
SETS=("$@")
NODES="${NODES:-1 4 16 64}"
CAMPAIGN="${CAMPAIGN:-200}"
REPEAT="${REPEAT:-3}"
scontrol ping >/dev/null || { echo "no Slurm controller answers (tests/slurm/cluster.sh up)" >&2; exit 2; }
C="$(sinfo -h -o %c | head -n1 | tr -d '+')"
W="$(mktemp -d /tmp/hilbench-slurm-overhead.XXXXXX)"
trap 'rm -rf "$W"' EXIT
now() { date +%s.%N; }

# Wait for job $1 to leave the queue's non-final states (poll 0.05 s).
wait_job() {
  while [ -n "$(squeue -h -j "$1" -t PENDING,RUNNING,COMPLETING,CONFIGURING -o %i 2>/dev/null)" ]; do
    sleep 0.05
  done
}

run_sweep() { # executor out
  local rc=0
  "$BENCH" sweep "$SWEEP" "${SETS[@]}" --executor "$1" --out "$2" >"$2.log" 2>&1 || rc=$?
  # 0: every point passed; 1: some failed a bound (still complete). 2: error.
  [ "$rc" -le 1 ] || { echo "bench sweep --executor $1 failed ($rc):" >&2; tail -20 "$2.log" >&2; exit 2; }
}

# REPEAT rounds, alternating which executor goes first; medians (the machine may be shared).
TL=(); TS=()
for r in $(seq "$REPEAT"); do
  for ex in $( [ $((r % 2)) -eq 1 ] && echo "local slurm" || echo "slurm local"); do
    rm -rf "$W/$ex"
    t0=$(now); run_sweep "$ex" "$W/$ex"; t1=$(now)
    d=$(python3 -c "print(f'{$t1 - $t0:.2f}')")
    if [ "$ex" = local ]; then TL+=("$d"); else TS+=("$d"); fi
  done
done
med() { python3 -c "import statistics,sys; print(statistics.median(map(float, sys.argv[1:])))" "$@"; }
T_LOCAL=$(med "${TL[@]}"); T_SLURM=$(med "${TS[@]}")
echo "wall times local: ${TL[*]} s; slurm: ${TS[*]} s (medians used)"
P=$(python3 -c "import json,sys; print(len(json.load(open(sys.argv[1]))['rows']))" "$W/local/sweep.json")

t0=$(now); id=$(sbatch --parsable --wrap=true -o /dev/null); wait_job "$id"; t1=$(now)
L=$(python3 -c "print($t1 - $t0)")
t0=$(now); id=$(sbatch --parsable --wrap=true --array="0-$((P - 1))" -o /dev/null); wait_job "$id"; t1=$(now)
T_NOOP=$(python3 -c "print($t1 - $t0)")

python3 - "$SWEEP" "$P" "$C" "$T_LOCAL" "$T_SLURM" "$L" "$T_NOOP" "$CAMPAIGN" $NODES <<'PY'
import math, sys
sweep, P, c = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
t_local, t_slurm, L, t_noop = map(float, sys.argv[4:8])
campaign = int(sys.argv[8]); nodes = [int(n) for n in sys.argv[9:]]
t_p = t_local * c / P
o = (t_slurm - t_local) * c / P
o0 = (t_noop - L) * c / P
print(f"sweep {sweep}: {P} points, node of {c} CPUs")
print(f"  local  (--jobs {c}): {t_local:7.2f} s  = {t_p:.3f} core-s a point, {3600 * P / t_local:.0f} points/h")
print(f"  slurm  (one array): {t_slurm:7.2f} s  = {3600 * P / t_slurm:.0f} points/h; ratio slurm/local {t_slurm / t_local:.2f}")
print(f"  overhead per point on Slurm: o = (T_slurm - T_local) * c / P = {o:.3f} s")
rounds = math.ceil(P / c)
print(f"  Slurm alone: one no-op task L = {L:.2f} s submit-to-done; a {P}-task no-op array {t_noop:.2f} s, o0 = {o0:.3f} s a task")
print(f"    = a round of {c} tasks every {(t_noop - L) / max(rounds - 1, 1):.2f} s (slurmctld refills freed CPUs on its scheduling passes, not at once)")
print(f"projection, {campaign} points like these, T(N) = L + ceil({campaign} / (N*{c})) * (t_p + o):")
for n in nodes:
    t = L + math.ceil(campaign / (n * c)) * (t_p + o)
    print(f"  N = {n:3d} nodes: {t:8.1f} s   (local on this machine: {math.ceil(campaign / c) * t_p:.1f} s)")
PY
