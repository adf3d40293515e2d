#!/usr/bin/env bash
# The main job: the whole MIVIDA experiment (data-driven-lpv-mivida.md, section IV) on the
# embedded default bus (the simulated bus, virtual time):
#   1. identify P2 (and P1) over the bus         bench identify mivida …      → out/mivida/identify/
#   2. design the LPV controller from that FRF   bench design mivida --frf …  → out/mivida/design/
#   3. run it: fixed ρ at the paper's Table I frequencies, the 1 Hz / 2 s sweep (Fig. 8)
#      and the 10 Hz / 5 s steps (Fig. 9)        bench run mivida-* --controller …
#   4. one report over all of it                 scripts/mivida-report.py     → out/mivida/report.html
# Exit 0 when every step ran and every metric bound held, 1 when a bound failed, 2 on an error.
# Env: OUT (default out/mivida); PACE="" paces the runs to the wall clock instead of --sim-time;
#      RHO_HZ (default "35 40 50 60 70 80 85").
# The fin-servo bench-core run is `target/release/bench run` (docs in README.md).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release -q -p bench
export OPENBLAS_NUM_THREADS=1  # clarabel's SDP cones are small: threads only contend
B=target/release/bench
OUT="${OUT:-out/mivida}"
PACE="${PACE---sim-time}"
RHO_HZ="${RHO_HZ:-35 40 50 60 70 80 85}"
mkdir -p "$OUT"
worst=0
# step NAME CMD…: runs CMD, keeps the worst exit status; an error (exit ≥ 2) stops the job.
step() {
    local name="$1"; shift
    echo; echo "=== $name: $*"
    set +e; "$@"; local rc=$?; set -e
    echo "=== $name: exit $rc"
    [ "$rc" -le 1 ] || { echo "main job: $name failed (exit $rc)" >&2; exit 2; }
    [ "$rc" -le "$worst" ] || worst=$rc
}
step identify "$B" identify mivida --sim-time --amplitude 2.5 --split-band 10:40:0.03 --periods 320 \
    --quiet --out "$OUT/identify"
# 320 periods: the length at which the issue's literal 1 % rule holds (docs/identification.md;
# ≈ 90 s in virtual time). Its raw record is ≈ 5.5 GB: deleted; the FRF, plots and summary stay.
rm -f "$OUT"/identify/run.mcap "$OUT"/identify/experiments/*/run.mcap
step design "$B" design mivida --frf "$OUT/identify/frf.json" --out "$OUT/design"
C="$OUT/design/controller.json"
for f in $RHO_HZ; do
    step "fixed ${f} Hz" "$B" run mivida-fixed $PACE --quiet --controller "$C" --rho-hz "$f" --out "$OUT/fixed-$f"
done
step sweep "$B" run mivida-sweep $PACE --quiet --controller "$C" --out "$OUT/sweep"
step fast "$B" run mivida-fast $PACE --quiet --controller "$C" --out "$OUT/fast"
step report python3 scripts/mivida-report.py "$OUT"
echo; echo "main job: exit $worst; report: $OUT/report.html, summary: $OUT/summary.json"
exit "$worst"
