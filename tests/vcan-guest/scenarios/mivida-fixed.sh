#!/usr/bin/env bash
# Host-side preparation of the `mivida-fixed` scenario for the kernel-vcan test
# (issue 4: "the 60 Hz case also runs over kernel vcan in the CI guest").
#
#   scenarios/mivida-fixed.sh SHARE_DIR REPO_DIR     (run.sh calls it before the references)
#
# Designs the MIVIDA LPV controller on the host, before the guest boots (the
# guest's TCG CPU would take many minutes over the SDPs): the emulator's exact
# FRF (`bench identify mivida-fixed --true-frf`, no experiment) and
# `bench design mivida` with the design configuration in
# HILBENCH_VCAN_MIVIDA_DESIGN (default designs/mivida-vcan.toml, a CI-sized
# grid). The controller goes to SHARE/lpv-controller/controller.json, and the
# per-scenario settings run.sh and guest-test.sh read to
# SHARE/scenario-args/mivida-fixed.env:
#   SC_D          the controller's run time: the scenario's full 8 s (open loop
#                 0-3 s, closed-loop window [5, 8) s: a shorter run has no window)
#   SC_ARGS       both sides: --rho-hz 60 (the shaker held at 60 Hz)
#   SC_CTRL_ARGS  the controller side: --controller FILE
# SHARE is written literally ("$SHARE"), expanded where the file is sourced
# (the host's share directory for the reference, /share in the guest).
#
# Env: BENCH (default SHARE/bench), HILBENCH_VCAN_MIVIDA_DESIGN,
#   HILBENCH_VCAN_MIVIDA_RHO_HZ (60), HILBENCH_VCAN_MIVIDA_CONTROLLER=FILE (fly
#   FILE, no design), HILBENCH_CACHE (cache root, as run.sh: the design's cache).
set -euo pipefail
SHARE="$1"
REPO="$2"
BENCH="${BENCH:-$SHARE/bench}"
CFG="${HILBENCH_VCAN_MIVIDA_DESIGN:-$REPO/designs/mivida-vcan.toml}"
RHO_HZ="${HILBENCH_VCAN_MIVIDA_RHO_HZ:-60}"
# Not SHARE/<scenario name>: the guest runs in /share, and `bench run NAME` takes
# a path NAME before a built-in scenario of that name.
DIR="$SHARE/lpv-controller"
log() { printf '[vcan-guest] mivida-fixed: %s\n' "$*" >&2; }

rm -rf "$DIR"
mkdir -p "$DIR" "$SHARE/scenario-args"
t0=$(date +%s.%N)
"$BENCH" identify mivida-fixed --true-frf --quiet --out "$DIR/frf" > "$DIR/identify.stdout" 2>&1 ||
    { log "bench identify mivida-fixed --true-frf failed:"; cat "$DIR/identify.stdout" >&2; exit 1; }
t1=$(date +%s.%N)

# The design is deterministic in its inputs: the FRF files, the configuration,
# the design code and the locked crate versions (clarabel). Its controller is
# cached under a hash of all of them, so a run whose design inputs did not
# change does not solve the SDPs again.
KEY="$( { sha256sum "$DIR/frf/frf.json" "$DIR/frf/p1.json" "$CFG" "$REPO/Cargo.lock" | cut -d' ' -f1
          find "$REPO/controllers/src/lpv" "$REPO/bench/src/design" -name '*.rs' -print0 | sort -z | xargs -0 cat; } |
        sha256sum | cut -c1-16)"
CACHED="${HILBENCH_CACHE:-$REPO/.ci/cache}/vcan-guest/mivida-controller-$KEY"
if [ -n "${HILBENCH_VCAN_MIVIDA_CONTROLLER:-}" ]; then
    log "controller from HILBENCH_VCAN_MIVIDA_CONTROLLER=$HILBENCH_VCAN_MIVIDA_CONTROLLER (no design)"
    cp "$HILBENCH_VCAN_MIVIDA_CONTROLLER" "$DIR/controller.json"
elif [ -f "$CACHED/controller.json" ]; then
    log "controller from the cache $CACHED (same FRF, configuration, design code)"
    cp "$CACHED/controller.json" "$DIR/controller.json"
    cp "$CACHED/summary.json" "$DIR/design-summary.json" 2>/dev/null || true
else
    log "bench design mivida --config $CFG"
    # Exit 1 = the certificate failed: no controller to fly.
    "$BENCH" design mivida --frf "$DIR/frf/frf.json" --config "$CFG" --out "$DIR/design" > "$DIR/design.stdout" 2>&1 ||
        { log "bench design mivida --config $CFG failed:"; tail -n 30 "$DIR/design.stdout" >&2; exit 1; }
    cp "$DIR/design/controller.json" "$DIR/controller.json"
    cp "$DIR/design/summary.json" "$DIR/design-summary.json"
    if mkdir -p "$CACHED.tmp" && cp "$DIR/design/controller.json" "$DIR/design/summary.json" "$CACHED.tmp/"; then
        rm -rf "$CACHED" && mv "$CACHED.tmp" "$CACHED"
    else
        log "note: could not cache the controller in $CACHED"
    fi
fi
t2=$(date +%s.%N)
awk -v a="$t0" -v b="$t1" -v c="$t2" \
    'BEGIN{printf "[vcan-guest] mivida-fixed: true FRF %.1f s, controller %.1f s\n", b-a, c-b}' >&2
if [ -f "$DIR/design-summary.json" ]; then
    python3 -c '
import json, sys
m = json.load(open(sys.argv[1])).get("metrics", {})
keys = ("certificate_ok", "eta_alg1", "rho_interval_alg1_hz", "rho_interval_alg2_hz", "wall_s", "peak_rss_mb")
print("[vcan-guest] mivida-fixed: design " + ", ".join(f"{k} = {m.get(k)}" for k in keys))
' "$DIR/design-summary.json" >&2 || true
fi

# Lockstep (docs/plant-clock.md): the plant advances one period per SYNC and the
# controller waits for its answer, so the starved guest's lateness does not reach
# the loop and check_mivida.py gates the attenuation whenever lockstep held. The
# release backstop after 60 s of SYNC silence, not 1 s: the emulators run on until
# the harness stops them after the controller has exited and written its record
# (≈ 10 s under TCG), and a release there is no lockstep break.
# HILBENCH_VCAN_MIVIDA_PLANT_CLOCK=wall: the wall clock (gated only at rate).
if [ "${HILBENCH_VCAN_MIVIDA_PLANT_CLOCK:-sync}" = sync ]; then
    CLOCK_ARGS="--plant-clock sync --plant-sync-timeout-ms 60000"
else
    CLOCK_ARGS="--plant-clock wall"
fi

cat > "$SHARE/scenario-args/mivida-fixed.env" <<ENV
# Written by tests/vcan-guest/scenarios/mivida-fixed.sh (design: $CFG).
SC_D=8
# Lockstep under TCG runs the 8 s at ≈ 5 ms per cycle: the processes get 240 s of slack.
SC_SLACK=240
SC_ARGS="--rho-hz $RHO_HZ $CLOCK_ARGS"
SC_CTRL_ARGS="--controller \$SHARE/lpv-controller/controller.json"
ENV
