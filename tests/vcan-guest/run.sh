#!/usr/bin/env bash
# Kernel-vcan test of hilbench, the entry point CI calls.
#
#   tests/vcan-guest/run.sh [DURATION_S]        (default 5)
#
# 1. installs the apt packages it needs when missing (and the python mcap reader);
# 2. builds a fully static `bench` (crt-static, explicit --target) and copies it
#    to the share directory;
# 3. runs the reference on the simulated bus with virtual time;
# 4. runs guest-test.sh: inside a QEMU guest with a stock Debian kernel (this
#    host's kernel has no CAN), or directly on the host as root when the host
#    kernel has CAN (AF_CAN socket opens);
# 5. checks the result with check_vcan_run.py.
# Exit 0 only if everything passed.
#
# Env:
#   HILBENCH_CACHE       cache root (default <repo>/.ci/cache): kernel, initramfs
#   HILBENCH_VCAN_WORK   work dir (default <repo>/out/vcan-guest): share/, ref/
#   HILBENCH_BENCH_BIN   use this static bench binary instead of building one
#   HILBENCH_MODE        auto (default) | qemu | host
#   HILBENCH_ACCEL, HILBENCH_GUEST_TIMEOUT: see run-guest.sh
#   HILBENCH_VCAN_FAULTS=0 skips the fault campaign (default on; _CLOCK=sync|wall,
#   _WINDOW_MS, _CONTROLS=1: see below and tests/vcan-guest/README.md)
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(cd "$HERE/../.." && pwd)"
D="${1:-5}"
WORK="${HILBENCH_VCAN_WORK:-$REPO/out/vcan-guest}"
SHARE="$WORK/share"
REF="$WORK/ref"
MODE="${HILBENCH_MODE:-auto}"
SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
TARGET=x86_64-unknown-linux-gnu

log() { printf '[vcan-guest] %s\n' "$*" >&2; }
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN{printf "%.1f", b-a}'; }
T0=$(now)
TIMES=()

# ------------------------------------------------------------------ deps
t=$(now)
APT_DEPS=(qemu-system-x86 busybox-static can-utils kmod cpio iproute2 libopenblas-dev python3-pip)
need=()
for p in "${APT_DEPS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || need+=("$p")
done
if ((${#need[@]})); then
    # python3-pip is only needed when no pip is available at all
    if [[ " ${need[*]} " == *" python3-pip "* ]] && python3 -m pip --version >/dev/null 2>&1; then
        need=("${need[@]/python3-pip}")
    fi
    read -r -a need <<< "${need[*]}"
fi
if ((${#need[@]})); then
    log "apt-get install ${need[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}"
fi
if ! python3 -c 'import mcap.reader' 2>/dev/null; then
    log "pip install mcap"
    python3 -m pip install -q mcap 2>/dev/null || python3 -m pip install -q --user --break-system-packages mcap
fi
TIMES+=("deps: $(since "$t") s")

# ------------------------------------------------------------------ static bench
rm -rf "$SHARE" "$REF"
mkdir -p "$SHARE" "$REF" "$SHARE/cache"
t=$(now)
if [ -n "${HILBENCH_BENCH_BIN:-}" ]; then
    BIN="$HILBENCH_BENCH_BIN"
else
    [ -f "$REPO/bench/src/main.rs" ] || { log "no bench/src/main.rs"; exit 2; }
    [ -f /usr/lib/x86_64-linux-gnu/libopenblas.a ] || log "warning: no static libopenblas.a; the static link may fail"
    log "building static bench (release, $TARGET, crt-static)"
    (cd "$REPO" && RUSTFLAGS="-C target-feature=+crt-static" \
        cargo build --release --target "$TARGET" -p bench --no-default-features)
    BIN="${CARGO_TARGET_DIR:-$REPO/target}/$TARGET/release/bench"
fi
[ -x "$BIN" ] || { log "no bench binary at $BIN"; exit 2; }
if file -L "$BIN" | grep -q 'dynamically linked'; then
    log "warning: $BIN is dynamically linked; it will not run in the guest"
fi
# Stripped (no debug info): the guest copies it into its RAM before the runs.
strip -o "$SHARE/bench" "$BIN" 2>/dev/null || cp "$BIN" "$SHARE/bench"
TIMES+=("static bench build: $(since "$t") s")

# ------------------------------------------------------------------ reference
# Scenarios flown in the guest (each also on the simulated bus in virtual
# time as its reference) and the identification run. robot-state-feedback runs with
# 70-90 % of its cycles late under TCG: its control metrics are printed, not
# gated (comparability gate), and the frames the starved guest's kernel drops
# from its backlog after write() succeeded are gated on the kernel's own
# softnet drop count and on the receivers' E2E loss counts (check_vcan_run.py).
# mivida-fixed: the MIVIDA LPV law at 60 Hz (issue 4), its controller designed
# on the host by scenarios/mivida-fixed.sh (cached); attenuation gated only at rate.
# autopilot-steps: the pitch autopilot's full flight (issue 5) in lockstep, its
# run-time tables designed on the host by scenarios/autopilot-steps.sh; flight
# figures gated whenever lockstep held (check_autopilot.py).
SCENARIOS="${HILBENCH_VCAN_SCENARIOS:-fin-servo robot-state-feedback mivida-fixed autopilot-steps}"
# The identification is compared with the simulated bus's bit for bit (the
# guest runs it on the SYNC-clocked plant clock, below), not against the 1 %
# rule, which needs far longer experiments (docs/identification.md): 2 periods
# after 1 transient keep it ≈ 2-4 min of guest time under TCG.
IDENTIFY_ARGS="--sim-time --amplitude 2.5 --band-gain 10:40:0.1 --periods 2 --transient 1"
# Per-scenario preparation on the host (generic): scenarios/<name>.sh SHARE REPO,
# when it exists, prepares what the scenario needs (e.g. mivida-fixed: its
# controller, designed here) and writes SHARE/scenario-args/<name>.env, which
# the reference below and guest-test.sh source: SC_D (the controller's run
# time, default D), SC_ARGS (both sides), SC_CTRL_ARGS, SC_EMU_ARGS.
t=$(now)
for sc in $SCENARIOS; do
    if [ -f "$HERE/scenarios/$sc.sh" ]; then
        log "prepare: scenarios/$sc.sh"
        BENCH="$SHARE/bench" bash "$HERE/scenarios/$sc.sh" "$SHARE" "$REPO" || { log "preparing $sc failed"; exit 1; }
    fi
done
[ -d "$SHARE/scenario-args" ] && TIMES+=("scenario preparation: $(since "$t") s")
# sc_env SCENARIO: print the scenario's settings as shell assignments (defaults filled in).
sc_env() {
    ( SC_D="$D"; SC_ARGS=""; SC_CTRL_ARGS=""; SC_EMU_ARGS=""
      # shellcheck disable=SC1090
      [ -f "$SHARE/scenario-args/$1.env" ] && . "$SHARE/scenario-args/$1.env"
      printf 'SC_D=%q SC_ARGS=%q SC_CTRL_ARGS=%q SC_EMU_ARGS=%q\n' "$SC_D" "$SC_ARGS" "$SC_CTRL_ARGS" "$SC_EMU_ARGS" )
}
t=$(now)
for sc in $SCENARIOS; do
    eval "$(sc_env "$sc")"
    log "reference: bench run $sc --bus sim --sim-time --duration $SC_D $SC_ARGS $SC_CTRL_ARGS"
    set +e
    # TMPDIR: the autopilot's start-up LMI solve (seconds on the host, minutes under
    # TCG) is cached there under a hash of its inputs; the guest reads the same cache.
    # shellcheck disable=SC2086
    TMPDIR="$SHARE/cache" "$SHARE/bench" run "$sc" --bus sim --sim-time --duration "$SC_D" $SC_ARGS $SC_CTRL_ARGS --out "$REF/$sc" --quiet > "$WORK/ref-$sc.stdout" 2>&1
    rrc=$?
    set -e
    [ "$rrc" -le 1 ] || { log "reference run of $sc failed ($rrc):"; cat "$WORK/ref-$sc.stdout" >&2; exit 1; }
    [ "$rrc" -eq 0 ] || log "note: the reference run of $sc reports a failed metric bound (exit 1)"
done
if [ "${HILBENCH_VCAN_IDENTIFY:-1}" = 1 ]; then
    log "reference: bench identify mivida $IDENTIFY_ARGS"
    set +e
    # shellcheck disable=SC2086
    "$SHARE/bench" identify mivida --quiet $IDENTIFY_ARGS --out "$REF/identify" > "$WORK/ref-identify.stdout" 2>&1
    set -e
fi
TIMES+=("sim references: $(since "$t") s")

# ------------------------------------------------------------------ the test
cp "$HERE/guest-test.sh" "$SHARE/guest-test.sh"
printf 'D=%s\nSCENARIOS="%s"\n' "$D" "$SCENARIOS" > "$SHARE/guest.env"
# The host's start-up caches (the autopilot's LMI solution, see the reference runs).
printf 'export TMPDIR="$SHARE/cache"\n' >> "$SHARE/guest.env"
if [ "${HILBENCH_VCAN_IDENTIFY:-1}" = 1 ]; then
    # In the guest: real time on the kernel's vcan (no --sim-time), on the
    # SYNC-clocked plant clock (docs/plant-clock.md): the plant advances one
    # period per SYNC and the controller waits for its answer, so TCG's
    # lateness (every cycle late) does not reach the data and the FRF is gated
    # against the simulated bus's (check_vcan_identify.py).
    # HILBENCH_VCAN_PLANT_CLOCK=wall: the wall clock instead (then compared
    # only when the guest's loop ran at rate).
    # The plant clock's release backstop (a dead controller) after 10 s of SYNC
    # silence instead of the scenario's 1 s: the starved guest has paused the loop
    # for more than a second (CI host at load 15: 6 releases in one experiment),
    # which breaks lockstep.
    GUEST_IDENTIFY_ARGS="${IDENTIFY_ARGS/--sim-time /} --plant-clock ${HILBENCH_VCAN_PLANT_CLOCK:-sync} --plant-sync-timeout-ms 10000"
    printf 'IDENTIFY=mivida\nIDENTIFY_ARGS="%s"\n' "$GUEST_IDENTIFY_ARGS" >> "$SHARE/guest.env"
fi
# The guest's fault campaign (guest-test.sh FAULTS=1, judged by check_vcan_faults.py):
# the fin servo with stop_on_alarm on, so an alarm commands the safe state. On by
# default (HILBENCH_VCAN_FAULTS=0 skips it), on the SYNC-clocked plant clock
# (HILBENCH_VCAN_FAULTS_CLOCK=wall: the wall-clock campaign; tests/vcan-guest/README.md);
# HILBENCH_VCAN_FAULTS_WINDOW_MS: the controller's lockstep window (default 200);
# HILBENCH_VCAN_FAULTS_CONTROLS=1 adds the negative controls (each must fail its gate).
if [ "${HILBENCH_VCAN_FAULTS:-1}" = 1 ]; then
    sed 's/^stop_on_alarm = false/stop_on_alarm = true/' "$REPO/scenarios/fin-servo.toml" > "$SHARE/fin-servo-stop.toml"
    grep -q '^stop_on_alarm = true' "$SHARE/fin-servo-stop.toml" || { log "fin-servo.toml: no stop_on_alarm line to turn on"; exit 2; }
    # The negative control's scenario: the same with the sensor timeout out of reach.
    sed 's/^sensor_timeout_cycles = [0-9]*/sensor_timeout_cycles = 1000000/' "$SHARE/fin-servo-stop.toml" > "$SHARE/fin-servo-nodetect.toml"
    grep -q '^sensor_timeout_cycles = 1000000' "$SHARE/fin-servo-nodetect.toml" || { log "fin-servo.toml: no sensor_timeout_cycles line"; exit 2; }
    printf 'FAULTS=1\nFAULT_SCENARIO="$SHARE/fin-servo-stop.toml"\nFAULT_SCENARIO_NODETECT="$SHARE/fin-servo-nodetect.toml"\n' >> "$SHARE/guest.env"
    printf 'FAULT_CLOCK=%s\nFAULT_WINDOW_MS=%s\nFAULT_CONTROLS=%s\n' "${HILBENCH_VCAN_FAULTS_CLOCK:-sync}" \
        "${HILBENCH_VCAN_FAULTS_WINDOW_MS:-200}" "${HILBENCH_VCAN_FAULTS_CONTROLS:-0}" >> "$SHARE/guest.env"
fi
if [ "$MODE" = auto ]; then
    if python3 -c 'import socket; socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)' 2>/dev/null; then
        MODE=host
    else
        MODE=qemu
    fi
fi
t=$(now)
set +e
if [ "$MODE" = host ]; then
    log "host kernel has CAN: running guest-test.sh directly (root)"
    # Names that cannot clobber a developer's own vcan0.
    printf 'VCAN=hbvcan0\nNS_CTRL=hilbench-ctrl\nNS_EMU=hilbench-emu\n' >> "$SHARE/guest.env"
    $SUDO env SHARE="$SHARE" sh "$SHARE/guest-test.sh"
    grc=$?
else
    log "host kernel has no CAN: booting the QEMU guest"
    "$HERE/run-guest.sh" "$SHARE" guest-test.sh
    grc=$?
fi
set -e
TIMES+=("guest test ($MODE): $(since "$t") s")
[ "$grc" -eq 0 ] || { log "guest-test.sh failed ($grc)"; printf '  %s\n' "${TIMES[@]}" >&2; exit 1; }

# ------------------------------------------------------------------ check
t=$(now)
crc=0
for sc in $SCENARIOS; do
    log "check: $sc"
    python3 "$HERE/check_vcan_run.py" "$SHARE/out/$sc" --ref "$REF/$sc" || crc=1
done
if [ "${HILBENCH_VCAN_FAULTS:-1}" = 1 ]; then
    log "check: fault campaign"
    python3 "$HERE/check_vcan_faults.py" "$SHARE/out/faults" || crc=1
fi
if [ "${HILBENCH_VCAN_IDENTIFY:-1}" = 1 ]; then
    log "check: identify"
    python3 "$HERE/check_vcan_identify.py" "$SHARE/out" --ref "$REF/identify" || crc=1
fi
TIMES+=("check: $(since "$t") s")
TIMES+=("total: $(since "$T0") s")
log "timings:"
printf '  %s\n' "${TIMES[@]}" >&2
[ -f "$SHARE/out/steps.txt" ] && { log "guest steps (guest uptime, s):"; sed 's/^/  /' "$SHARE/out/steps.txt" >&2; }
exit "$crc"
