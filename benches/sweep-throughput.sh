#!/usr/bin/env bash
# Sweep throughput on the local executor (a script, not a cargo bench target, not a test).
#
# Runs the same sweep twice from scratch, with --jobs 1 and with --jobs N, and
# reports points per hour for each and their ratio (the speed-up of the
# worker pool); also the mean time of one point inside the sweep against one
# plain `bench run` of the same scenario (the per-point overhead of a worker
# process: start-up, scenario write, marker, merge share). Writes
# $OUT/sweep-throughput.json too. Reports, does not gate.
#
# Usage:  benches/sweep-throughput.sh
#         SWEEP=autopilot-monte-carlo SETS="--set draws=8" benches/sweep-throughput.sh
# Env:    SWEEP   sweep name or file (default fin-servo-gains: 16 points of ≈ 0.3 s)
#         SETS    extra arguments, e.g. "--set draws=4" (default none)
#         JOBS    N of the parallel run (default: nproc)
#         OUT     output folder (default out/sweep-throughput; the points' records are deleted after)
#         SKIP_BUILD=1  use the existing target/release/bench (BENCH=PATH: another binary)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
SWEEP="${SWEEP:-fin-servo-gains}"
SETS="${SETS:-}"
JOBS="${JOBS:-$(nproc)}"
OUT="${OUT:-out/sweep-throughput}"
BENCH="${BENCH:-$ROOT/target/release/bench}"
if [[ "${SKIP_BUILD:-0}" != 1 ]]; then
  cargo build --release -p bench >&2
fi
rm -rf "$OUT"
mkdir -p "$OUT"

now() { date +%s.%N; }
run_sweep() { # $1 jobs, $2 dir
  local t0 t1
  t0=$(now)
  # shellcheck disable=SC2086
  "$BENCH" sweep "$SWEEP" $SETS --jobs "$1" --out "$2" --quiet >"$2.stdout" 2>"$2.stderr" || true
  t1=$(now)
  echo "$t1 - $t0" | bc -l
}

T1=$(run_sweep 1 "$OUT/jobs1")
TN=$(run_sweep "$JOBS" "$OUT/jobsN")
N=$(python3 -c "import json,sys; print(json.load(open('$OUT/jobs1/sweep.json'))['counts']['points'])")
python3 - "$OUT" "$N" "$T1" "$TN" "$JOBS" "$SWEEP" <<'PY'
import json, sys
out, n, t1, tn, jobs, sweep = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
rows = json.load(open(f"{out}/jobs1/sweep.json"))["rows"]
walls = [json.load(open(f"{r['dir']}/point.json"))["wall_s"] for r in rows if r["status"] in ("pass", "fail")]
inner = sum(walls) / len(walls) if walls else float("nan")
res = {
    "sweep": sweep, "points": n, "jobs_parallel": jobs,
    "wall_s_jobs1": t1, "wall_s_jobsN": tn,
    "points_per_hour_jobs1": 3600 * n / t1, "points_per_hour_jobsN": 3600 * n / tn,
    "speedup": t1 / tn,
    "mean_run_s_inside_point": inner,
    "mean_point_s_jobs1": t1 / n,
    "overhead_per_point_s": t1 / n - inner,
}
json.dump(res, open(f"{out}/sweep-throughput.json", "w"), indent=2)
print(f"sweep {sweep}: {n} points")
print(f"  --jobs 1:      {t1:7.2f} s  {res['points_per_hour_jobs1']:9.0f} points/h")
print(f"  --jobs {jobs}:      {tn:7.2f} s  {res['points_per_hour_jobsN']:9.0f} points/h")
print(f"  ratio (jobs {jobs} / jobs 1 throughput): {res['speedup']:.2f}")
print(f"  one point: {t1/n:.3f} s in the sweep, of which the run {inner:.3f} s: {res['overhead_per_point_s']:.3f} s overhead (process start, scenario, marker, merge)")
PY
# The records are large (≈ 1–9 MB a point): keep the tables, drop the points.
rm -rf "$OUT"/jobs1/points "$OUT"/jobsN/points
