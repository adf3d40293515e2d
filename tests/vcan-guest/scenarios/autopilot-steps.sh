#!/usr/bin/env bash
# Host-side preparation of the `autopilot-steps` flight for the kernel-vcan test
# (issue 5: "one flight also over kernel vcan in the CI guest").
#
#   scenarios/autopilot-steps.sh SHARE_DIR REPO_DIR     (run.sh calls it before the references)
#
# The autopilot designs its run-time tables when a run starts (four
# Glover–McFarlane syntheses with their margins, the covering sweep, the
# LMI (24) solve, the plant and trim tables: ≈ 1-4 s of host CPU), which the
# guest's emulated CPU would stretch to minutes. So the tables are designed
# here, on the host, by a 10 ms run of the scenario on the simulated bus with
# `--controller FILE` (FILE absent: designed and written there;
# bench/src/design/autopilot_tables.rs), and the guest's controller and the
# reference load the same FILE (refused if designed for other inputs).
# Per-scenario settings to SHARE/scenario-args/autopilot-steps.env:
#   SC_D          10 s: the scenario's full flight (six steps, Mach 3 -> 1.5,
#                 every design point and overlap; the flight itself costs
#                 ≈ 0.3 s of host CPU, the bus round trips under TCG dominate)
#   SC_ARGS       both sides: lockstep (--plant-clock sync, release after 60 s
#                 of SYNC silence: the emulators run on until the harness stops
#                 them after the controller has exited)
#   SC_CTRL_ARGS  the controller side: --controller FILE
#   SC_SLACK      the processes' timeouts beyond SC_D, s
# SHARE is written literally ("$SHARE"), expanded where the file is sourced.
#
# Env: BENCH (default SHARE/bench); HILBENCH_VCAN_AUTOPILOT_PLANT_CLOCK=wall
#   (the wall clock: flight figures then only printed).
set -euo pipefail
SHARE="$1"
REPO="$2"
BENCH="${BENCH:-$SHARE/bench}"
SC=autopilot-steps
# Not SHARE/<scenario name>: `bench run NAME` takes a path NAME before a built-in.
DIR="$SHARE/autopilot-tables"
log() { printf '[vcan-guest] %s: %s\n' "$SC" "$*" >&2; }

rm -rf "$DIR"
mkdir -p "$DIR" "$SHARE/scenario-args" "$SHARE/cache"
t0=$(date +%s.%N)
# TMPDIR: the LMI (24) solution's cache, shared with the reference and the guest.
TMPDIR="$SHARE/cache" "$BENCH" run "$SC" --bus sim --sim-time --duration 0.01 --quiet \
    --controller "$DIR/tables.json" --out "$DIR/design-run" > "$DIR/design.stdout" 2>&1 || true
[ -s "$DIR/tables.json" ] || { log "designing the run-time tables failed:"; cat "$DIR/design.stdout" >&2; exit 1; }
awk -v a="$t0" -v b="$(date +%s.%N)" -v s="$(wc -c < "$DIR/tables.json")" \
    'BEGIN{printf "[vcan-guest] autopilot-steps: run-time tables designed on the host in %.1f s (%d bytes)\n", b-a, s}' >&2

if [ "${HILBENCH_VCAN_AUTOPILOT_PLANT_CLOCK:-sync}" = sync ]; then
    CLOCK_ARGS="--plant-clock sync --plant-sync-timeout-ms 60000"
else
    CLOCK_ARGS="--plant-clock wall"
fi
cat > "$SHARE/scenario-args/$SC.env" <<ENV
# Written by tests/vcan-guest/scenarios/autopilot-steps.sh.
SC_D=10
# Lockstep under TCG runs the 10 s at several ms per cycle: the processes get 240 s of slack.
SC_SLACK=240
SC_ARGS="$CLOCK_ARGS"
SC_CTRL_ARGS="--controller \$SHARE/autopilot-tables/tables.json"
ENV
