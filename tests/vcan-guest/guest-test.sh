#!/bin/sh
# The kernel-vcan test proper. Runs inside the vcan guest (as /share/guest-test.sh,
# started by the initramfs' /init) or, on a host whose kernel has CAN, directly
# as root (run.sh does that). POSIX sh / busybox ash.
#
# 1. loads can, can-raw, can-gw, vcan, vxcan (no-op if loaded or built in);
# 2. smoke checks: 1000 paced frames on a plain vcan in the root namespace,
#    and 500 across the vxcan pair, counted at candump;
# 3. namespaces `ctrl` and `emu` joined by vxcan0 (ctrl) <-> vxcan1 (emu);
#    runs each scenario of SCENARIOS, emulator side in emu and controller
#    side in ctrl, with candump -r 4194304 -L on vxcan0 capturing everything the
#    controller saw;
# 4. with IDENTIFY set, `bench identify $IDENTIFY $IDENTIFY_ARGS` over a vcan.
#
# Results in $SHARE/out: per scenario out/<name>/{emu,ctrl}/ (the bench's
# run.mcap, summary.json, junit.xml), candump.log, emu.exit, ctrl.exit;
# out/identify/ and identify.exit; smoke.txt, steps.txt.
# Exit code 0 only if the smoke checks pass and both bench sides exit 0 or 1
# (1 = a metric bound failed: check_vcan_run.py judges which).
#
# Settings (environment, or $SHARE/guest.env which is sourced):
#   D=5               controller run time in seconds (emulators run D+3)
#   SCENARIOS="fin-servo"   scenarios to run (default: $SCENARIO, fin-servo)
#   IDENTIFY=mivida IDENTIFY_ARGS="--periods 8 ..."   identification run (optional)
#   VCAN=vcan0        name of the smoke-test vcan in the root namespace
#   NS_CTRL=ctrl NS_EMU=emu
#   HILBENCH_STANDIN=1  no bench: run a cangen/candump stand-in across vxcan
#                       (harness development only; CI never sets it)

SHARE="${SHARE:-$(cd "$(dirname "$0")" && pwd)}"
[ -f "$SHARE/guest.env" ] && . "$SHARE/guest.env"
D="${D:-5}"
SCENARIO="${SCENARIO:-fin-servo}"
VCAN="${VCAN:-vcan0}"
NS_CTRL="${NS_CTRL:-ctrl}"
NS_EMU="${NS_EMU:-emu}"
BENCH="${BENCH:-$SHARE/bench}"
# Run the bench from the guest's RAM, not the 9p share: with OpenBLAS's kernels linked
# in, its text is 37 MB, and mlockall faulted all of it in over 9p under TCG at each
# start (≈ 9 s: the emulators' run was over before the controller's first cycle).
if [ -f "$BENCH" ] && cp "$BENCH" /tmp/bench 2>/dev/null; then BENCH=/tmp/bench; fi
OUT="$SHARE/out"

# iproute2's ip, by full path: busybox ash runs its own `ip` applet (no vxcan,
# no netns) before looking at PATH.
IP=""
for c in /sbin/ip-full /usr/sbin/ip /sbin/ip /usr/bin/ip /bin/ip; do
    [ -x "$c" ] && [ ! -L "$c" -o "$(readlink "$c")" != busybox ] && { IP="$c"; break; }
done
[ -n "$IP" ] || { echo "guest-test: no iproute2 ip found"; exit 2; }
MODPROBE=modprobe
[ -x /sbin/modprobe-kmod ] && MODPROBE=/sbin/modprobe-kmod

uptime_s() { cut -d' ' -f1 /proc/uptime; }
T_START="$(uptime_s)"
step() { # step NAME: prints and records the time since the script started
    t="$(uptime_s)"
    echo "guest-test: [$(awk -v a="$T_START" -v b="$t" 'BEGIN{printf "%7.2f", b-a}') s] $*"
    echo "$t $*" >> "$OUT/steps.txt"
}
# Smoke-test candumps run with -r 4 MiB (SO_RCVBUFFORCE) like the bench's own
# sockets (the default queue holds ≈ 200 frames); the run capture below has 32 MB.
# stop_int PID...: SIGINT (candump flushes and exits on it), SIGKILL after 3 s
stop_int() {
    for p in "$@"; do kill -INT "$p" 2>/dev/null; done
    for p in "$@"; do
        i=0
        while kill -0 "$p" 2>/dev/null && [ "$i" -lt 30 ]; do sleep 0.1; i=$((i + 1)); done
        kill -0 "$p" 2>/dev/null && { echo "guest-test: pid $p ignored SIGINT, killing"; kill -KILL "$p"; }
        wait "$p" 2>/dev/null
    done
}
fail() { echo "guest-test: FAIL: $*"; echo "FAIL: $*" >> "$OUT/steps.txt"; sync; exit 1; }

rm -rf "$OUT"
mkdir -p "$OUT"
: > "$OUT/steps.txt"
step "start (D=$D s, scenario $SCENARIO, ip=$IP)"

cleanup() {
    [ -n "${CANDUMP_PID:-}" ] && kill -INT "$CANDUMP_PID" 2>/dev/null
    "$IP" netns del "$NS_CTRL" 2>/dev/null
    "$IP" netns del "$NS_EMU" 2>/dev/null
    "$IP" link del "$VCAN" 2>/dev/null
}
trap cleanup EXIT

# ------------------------------------------------------------------ modules
for m in can can_raw can_gw vcan vxcan; do
    [ -d "/sys/module/$m" ] && continue
    "$MODPROBE" "$m" || fail "modprobe $m"
done
step "modules loaded"

# ------------------------------------------------------------------ smoke: vcan
"$IP" link del "$VCAN" 2>/dev/null
"$IP" link add dev "$VCAN" type vcan || fail "ip link add $VCAN type vcan"
"$IP" link set "$VCAN" up || fail "ip link set $VCAN up"
candump -r 4194304 -L "$VCAN" > /tmp/smoke-vcan.log &
p=$!
sleep 0.5
# Paced 1 ms apart: an unpaced flood loses frames at candump under TCG.
cangen "$VCAN" -g 1 -n 1000 -I 123 -L 8 -D i || fail "cangen on $VCAN"
sleep 0.5
stop_int "$p"
n_vcan="$(grep -c ' 123#' /tmp/smoke-vcan.log)"
echo "vcan $VCAN: sent 1000, candump saw $n_vcan" | tee "$OUT/smoke.txt"
[ "$n_vcan" -eq 1000 ] || fail "vcan smoke: $n_vcan of 1000 frames"
"$IP" link del "$VCAN"
step "vcan smoke ok ($n_vcan/1000)"

# ------------------------------------------------------------------ namespaces + vxcan
"$IP" netns del "$NS_CTRL" 2>/dev/null
"$IP" netns del "$NS_EMU" 2>/dev/null
"$IP" netns add "$NS_CTRL" || fail "ip netns add $NS_CTRL"
"$IP" netns add "$NS_EMU" || fail "ip netns add $NS_EMU"
"$IP" link add vxcan0 type vxcan peer name vxcan1 netns "$NS_EMU" || fail "ip link add vxcan"
"$IP" link set vxcan0 netns "$NS_CTRL" || fail "move vxcan0 to $NS_CTRL"
for ns in "$NS_CTRL" "$NS_EMU"; do "$IP" -n "$ns" link set lo up; done
# CAN FD MTU (72): scenarios with bus.fd = true send FD frames; classic frames pass too.
"$IP" -n "$NS_CTRL" link set vxcan0 mtu 72 || fail "vxcan0 mtu 72"
"$IP" -n "$NS_EMU" link set vxcan1 mtu 72 || fail "vxcan1 mtu 72"
"$IP" -n "$NS_CTRL" link set vxcan0 up || fail "vxcan0 up"
"$IP" -n "$NS_EMU" link set vxcan1 up || fail "vxcan1 up"
"$IP" -n "$NS_CTRL" -d link show vxcan0 | head -n 3
"$IP" -n "$NS_EMU" -d link show vxcan1 | head -n 3
step "namespaces $NS_CTRL/$NS_EMU with vxcan0<->vxcan1 up"

# smoke across the pair, both directions' ends captured
# Background processes are started as `"$IP" netns exec NS prog &` directly, never
# through a shell function: a function in the background is a subshell, which
# ignores SIGINT (non-interactive shell) and would leave candump running.
in_ns() { ns="$1"; shift; "$IP" netns exec "$ns" "$@"; }
"$IP" netns exec "$NS_EMU" candump -r 4194304 -L vxcan1 > /tmp/smoke-vx1.log &
p1=$!
"$IP" netns exec "$NS_CTRL" candump -r 4194304 -L vxcan0 > /tmp/smoke-vx0.log &
p0=$!
sleep 0.5
in_ns "$NS_CTRL" cangen vxcan0 -g 1 -n 500 -I 124 -L 8 -D i || fail "cangen on vxcan0"
sleep 0.5
stop_int "$p0" "$p1"
n_vx1="$(grep -c ' 124#' /tmp/smoke-vx1.log)"
n_vx0="$(grep -c ' 124#' /tmp/smoke-vx0.log)"
echo "vxcan0->vxcan1: sent 500, candump vxcan1 saw $n_vx1, candump vxcan0 (local echo) saw $n_vx0" | tee -a "$OUT/smoke.txt"
[ "$n_vx1" -eq 500 ] || fail "vxcan smoke: $n_vx1 of 500 frames reached $NS_EMU"
step "vxcan smoke ok ($n_vx1/500)"

# ------------------------------------------------------------------ stand-in (development only)
if [ "${HILBENCH_STANDIN:-0}" = 1 ]; then
    "$IP" netns exec "$NS_CTRL" candump -r 4194304 -L vxcan0 > "$OUT/candump.log" &
    CANDUMP_PID=$!
    "$IP" netns exec "$NS_EMU" candump -r 4194304 -L vxcan1 > "$OUT/candump-emu.log" &
    pe=$!
    sleep 0.5
    "$IP" netns exec "$NS_EMU" cangen vxcan1 -g 1 -n 1000 -I 181 -L 8 -D i &
    pg=$!
    in_ns "$NS_CTRL" cangen vxcan0 -g 1 -n 1000 -I 201 -L 8 -D i
    wait "$pg"
    sleep 0.5
    stop_int "$CANDUMP_PID" "$pe"; CANDUMP_PID=""
    a="$(wc -l < "$OUT/candump.log")"; b="$(wc -l < "$OUT/candump-emu.log")"
    echo "stand-in: candump vxcan0 $a lines, vxcan1 $b lines (expect 2000 each)"
    sync
    step "stand-in done"
    [ "$a" -eq 2000 ] && [ "$b" -eq 2000 ] || fail "stand-in lost frames"
    exit 0
fi

# ------------------------------------------------------------------ the bench
[ -x "$BENCH" ] || fail "no bench binary at $BENCH (run.sh copies the static build there)"
# The bench asks for SCHED_FIFO 80 on the controller side only; at normal
# priority the emulators were starved under TCG (2947 FIN_FB for 5000 SYNCs,
# 24 watchdog trips) and the loop no longer resembled the simulated one. So
# they run SCHED_FIFO 75 (below the controller, above candump's 70).
RT=""; RT_EMU=""
command -v chrt >/dev/null 2>&1 && chrt -f 70 true 2>/dev/null && { RT="chrt -f 70"; RT_EMU="chrt -f 75"; }

# run_split SCENARIO DIR: emulators in $NS_EMU and the controller in $NS_CTRL,
# two processes over the vxcan pair, candump on the controller's side.
# Per-scenario settings (generic): $SHARE/scenario-args/<name>.env, when run.sh
# wrote one (tests/vcan-guest/scenarios/<name>.sh), sets SC_D (the controller's
# run time, default D), SC_ARGS (both sides' extra `bench run` arguments),
# SC_CTRL_ARGS and SC_EMU_ARGS (one side's), SC_SLACK (default 60). The emulators run up to SC_D + SC_SLACK s
# and are stopped (SIGTERM: the bench closes its record and writes its summary)
# as soon as the controller has exited: a starved guest's controller may start
# seconds late, and emulators with a fixed D + 3 s could end before it did.
run_split() {
    sc="$1"; dir="$2"
    mkdir -p "$dir/emu" "$dir/ctrl"
    SC_D="$D"; SC_SLACK=60; SC_ARGS=""; SC_CTRL_ARGS=""; SC_EMU_ARGS=""
    # shellcheck disable=SC1090
    [ -f "$SHARE/scenario-args/$sc.env" ] && . "$SHARE/scenario-args/$sc.env"
    step "$sc: starting emulators in $NS_EMU (until the controller exits, at most $((SC_D + SC_SLACK)) s) $SC_ARGS $SC_EMU_ARGS"
    rm -f "$dir/emu.pid"
    (
        # busybox's timeout execs the command in its own process (and coreutils'
        # forwards SIGTERM), chrt and `ip netns exec` exec in place: the pid
        # written here is the one to signal.
        # shellcheck disable=SC2086
        timeout $((SC_D + SC_SLACK + 30)) $RT_EMU "$IP" netns exec "$NS_EMU" "$BENCH" run "$sc" --bus vxcan1 --side emulators \
            --duration $((SC_D + SC_SLACK)) $SC_ARGS $SC_EMU_ARGS --out "$dir/emu" > "$dir/emu.stdout" 2>&1 &
        echo $! > "$dir/emu.pid"
        wait $!
        echo $? > "$dir/emu.exit"
    ) &
    EMU_PID=$!
    sleep 1
    # candump first, so the capture holds every frame of the controller's run.
    # The controller runs SCHED_FIFO 80 with mlockall: at normal priority candump
    # is starved and its socket queue overflows (measured: 3713 of 19765 frames
    # captured under TCG). So: SCHED_FIFO 70 where chrt exists, and a 32 MB
    # receive buffer (candump sets it with SO_RCVBUFFORCE as root).
    # It writes to tmpfs, copied to the share afterwards: 9p writes from a starved
    # guest stalled candump (a capture that stopped 1.4 s into a 5 s run).
    CAPTURE="$(mktemp /tmp/candump.XXXXXX)"
    $RT "$IP" netns exec "$NS_CTRL" candump -r 33554432 -L vxcan0 > "$CAPTURE" &
    CANDUMP_PID=$!
    sleep 0.3
    # The kernel's per-CPU backlog drop counters (softnet_stat, 2nd column):
    # a starved guest drops frames there after the sender's write() succeeded.
    cat /proc/net/softnet_stat > "$dir/softnet-before.txt" 2>/dev/null
    step "$sc: starting controller in $NS_CTRL (duration $SC_D s) $SC_ARGS $SC_CTRL_ARGS"
    # shellcheck disable=SC2086
    timeout $((SC_D + SC_SLACK)) "$IP" netns exec "$NS_CTRL" "$BENCH" run "$sc" --bus vxcan0 --side controller \
        --duration "$SC_D" $SC_ARGS $SC_CTRL_ARGS --out "$dir/ctrl" > "$dir/ctrl.stdout" 2>&1
    echo $? > "$dir/ctrl.exit"
    step "$sc: controller exited $(cat "$dir/ctrl.exit")"
    # The controller is done: stop the emulators (SIGTERM, SIGKILL after 30 s).
    ep="$(cat "$dir/emu.pid" 2>/dev/null)"
    if [ -n "$ep" ] && kill -TERM "$ep" 2>/dev/null; then
        i=0
        while [ ! -f "$dir/emu.exit" ] && [ "$i" -lt 300 ]; do sleep 0.1; i=$((i + 1)); done
        [ -f "$dir/emu.exit" ] || { echo "guest-test: $sc: emulators ignored SIGTERM, killing"; kill -KILL "$ep" 2>/dev/null; }
    fi
    wait "$EMU_PID"
    step "$sc: emulators exited $(cat "$dir/emu.exit" 2>/dev/null || echo '?')"
    # candump (FIFO 70) gets no CPU while a late controller (FIFO 80) catches up:
    # its frames wait in the 32 MB socket queue, and under TCG writing them out
    # takes seconds. SIGINT ends candump at once, dropping what is still queued
    # (measured: a robot run's capture ended 2.4 s into 10 s of frames), so wait
    # until the capture stops growing (1 s unchanged, at most 120 s).
    i=0; last=-1; size="$(wc -c < "$CAPTURE")"
    while [ "$size" != "$last" ] && [ "$i" -lt 120 ]; do
        last="$size"; sleep 1; i=$((i + 1)); size="$(wc -c < "$CAPTURE")"
    done
    step "$sc: candump drained its queue ($i s)"
    stop_int "$CANDUMP_PID"; CANDUMP_PID=""
    cp "$CAPTURE" "$dir/candump.log" && rm -f "$CAPTURE"
    cat /proc/net/softnet_stat > "$dir/softnet-after.txt" 2>/dev/null
    sync
    step "$sc: candump stopped: $(wc -l < "$dir/candump.log") frames captured"
    for s in ctrl emu; do
        echo "----- $sc: bench $s output (last 15 lines) -----"
        tail -n 15 "$dir/$s.stdout"
    done
    # bench exit status: 0 all metric bounds held, 1 a bound failed, 2 error.
    # An error fails here; a failed bound is left to check_vcan_run.py, which
    # tells a timing bound (TCG timers: reported, not gated) from a control one.
    for s in ctrl emu; do
        rc="$(cat "$dir/$s.exit" 2>/dev/null)"
        case "$rc" in
            0) ;;
            1) echo "guest-test: $sc: $s side reports a failed metric bound (exit 1); the host checker decides" ;;
            *) fail "$sc: $s side exited ${rc:-?}" ;;
        esac
    done
}

# SCENARIOS (guest.env) lists the scenarios to run, each into out/<name>/.
for sc in ${SCENARIOS:-$SCENARIO}; do
    run_split "$sc" "$OUT/$sc"
done

# FAULTS=1 (guest.env): a small fault campaign over the vxcan pair (fin servo,
# scenario $FAULT_SCENARIO: stop_on_alarm on). Faults come from the controller's
# fault layer (--fault, as on every bus); a node crash is the emulator process
# killed with SIGKILL, then started afresh. candump on vxcan0 is the independent
# capture. Judged on the host by check_vcan_faults.py. Each case: out/faults/<case>/.
#
# FAULT_CLOCK=sync (default): both sides on the SYNC-clocked plant clock
# ("lockstep", docs/plant-clock.md). The controller's receive window is
# FAULT_WINDOW_MS (its --plant-sync-timeout-ms): each cycle waits up to that long
# for its answers, so a starved guest's late emulators are not a loss, while a
# lost, corrupted or never-sent answer still makes the cycle stale (after the
# window) and 3 stale cycles raise the alarm. The emulators' own release
# backstop is FAULT_RELEASE_MS (their --plant-sync-timeout-ms: the harness stops
# them, so it only matters for a dead controller). Fault windows stay on the
# run's wall-time axis; each stale cycle costs a window, so the burst is 20
# frames (the host campaign's), the corruption lasts 2 s and the 10 % drops 3 s
# (≈ 5 lost frames per second of window at 200 ms). Controller runs of 2 s (kill
# case 3 s) of cycles: in lockstep they take as long as the guest needs.
# FAULT_CLOCK=wall: the wall-clock campaign of before (200-frame burst, 0.5 s of
# corruption, kill case 10 s).
FAULT_CLOCK="${FAULT_CLOCK:-sync}"
FAULT_WINDOW_MS="${FAULT_WINDOW_MS:-200}"
FAULT_RELEASE_MS="${FAULT_RELEASE_MS:-60000}"
FAULT_SLACK=120
if [ "$FAULT_CLOCK" = sync ]; then
    FCTRL_ARGS="--plant-clock sync --plant-sync-timeout-ms $FAULT_WINDOW_MS"
    FEMU_ARGS="--plant-clock sync --plant-sync-timeout-ms $FAULT_RELEASE_MS"
else
    FCTRL_ARGS="--plant-clock wall"; FEMU_ARGS="--plant-clock wall"
fi
# fault_emu_start DIR SUB: the emulator side into DIR/SUB (until stopped, at most
# FAULT_SLACK s); its pid (the bench itself: timeout, chrt and `ip netns exec`
# exec in place) in DIR/SUB.pid, its exit code in DIR/SUB.exit.
fault_emu_start() {
    rm -f "$1/$2.pid" "$1/$2.exit"
    (
        # shellcheck disable=SC2086
        timeout $((FAULT_SLACK + 30)) $RT_EMU "$IP" netns exec "$NS_EMU" "$BENCH" run "$FAULT_SCENARIO" --bus vxcan1 \
            --side emulators --duration "$FAULT_SLACK" --quiet $FEMU_ARGS --out "$1/$2" > "$1/$2.stdout" 2>&1 &
        echo $! > "$1/$2.pid"
        wait $!
        echo $? > "$1/$2.exit"
    ) &
}
# fault_emu_stop DIR SUB: SIGTERM (the bench closes its record), SIGKILL after 30 s.
fault_emu_stop() {
    ep="$(cat "$1/$2.pid" 2>/dev/null)"
    if [ -n "$ep" ] && kill -TERM "$ep" 2>/dev/null; then
        i=0
        while [ ! -f "$1/$2.exit" ] && [ "$i" -lt 300 ]; do sleep 0.1; i=$((i + 1)); done
        [ -f "$1/$2.exit" ] || { echo "guest-test: $2 ignored SIGTERM, killing"; kill -KILL "$ep" 2>/dev/null; }
    fi
}
# fault_emu_wait DIR SUB: until the emulator side is up (its record exists: the
# bench creates run.mcap after locking its memory, just before its threads
# start; at most 60 s), then 0.5 s. A fixed `sleep 1` was not enough under TCG:
# the emulators answered their first SYNC 1.36 s into the controller's run, and
# the lockstep controller had raised a start-up alarm by then.
fault_emu_wait() {
    i=0
    while [ ! -f "$1/$2/run.mcap" ] && [ ! -f "$1/$2.exit" ] && [ "$i" -lt 600 ]; do sleep 0.1; i=$((i + 1)); done
    sleep 0.5
    step "faults: $(basename "$1"): $2 up after $(awk -v i="$i" 'BEGIN{printf "%.1f", i / 10 + 0.5}') s"
}
fault_candump_start() {
    CAPTURE="$(mktemp /tmp/candump.XXXXXX)"
    $RT "$IP" netns exec "$NS_CTRL" candump -r 33554432 -L vxcan0 > "$CAPTURE" &
    CANDUMP_PID=$!
    sleep 0.3
}
# fault_case NAME D SPEC...: emulators, candump, then the controller with --fault SPEC.
fault_case() {
    name="$1"; fd="$2"; shift 2
    dir="$OUT/faults/$name"; mkdir -p "$dir/emu" "$dir/ctrl"
    fargs=""; for f in "$@"; do fargs="$fargs --fault $f"; done
    step "faults: $name ($FAULT_CLOCK clock): $*"
    fault_emu_start "$dir" emu
    EMU_PID=$!
    fault_emu_wait "$dir" emu
    fault_candump_start
    # shellcheck disable=SC2086
    timeout $((fd + FAULT_SLACK)) "$IP" netns exec "$NS_CTRL" "$BENCH" run "$FAULT_SCENARIO" --bus vxcan0 --side controller \
        --duration "$fd" --quiet $FCTRL_ARGS $FAULT_CTRL_EXTRA $fargs --out "$dir/ctrl" > "$dir/ctrl.stdout" 2>&1
    echo $? > "$dir/ctrl.exit"
    fault_emu_stop "$dir" emu
    wait "$EMU_PID"
    fault_capture_done "$dir"
}
# fault_capture_done DIR: drain candump (as run_split does) into DIR/candump.log.
fault_capture_done() {
    i=0; last=-1; size="$(wc -c < "$CAPTURE")"
    while [ "$size" != "$last" ] && [ "$i" -lt 60 ]; do
        last="$size"; sleep 1; i=$((i + 1)); size="$(wc -c < "$CAPTURE")"
    done
    stop_int "$CANDUMP_PID"; CANDUMP_PID=""
    cp "$CAPTURE" "$1/candump.log" && rm -f "$CAPTURE"
    sync
    step "faults: $(basename "$1"): controller exited $(cat "$1/ctrl.exit"), $(wc -l < "$1/candump.log") frames captured"
}
# kill_case D AFTER_FB DOWN_S [NAME [KILL]]: the emulator process is SIGKILLed once
# candump has captured AFTER_FB FIN_FB frames (the loop is running: a starved
# guest's controller may take seconds to its first cycle, so a fixed delay could
# kill the emulator before it ever answered), and a new one is started DOWN_S
# later in the same namespace. kill.txt: guest uptime and the FIN_FB frames
# candump had written at each step (the checker places the kill in the capture
# with it). KILL=0: the same case without the kill (the negative control).
kill_case() {
    fd="$1"; after_fb="$2"; down="$3"; name="${4:-emulator-killed}"; dokill="${5:-1}"
    dir="$OUT/faults/$name"; mkdir -p "$dir/emu" "$dir/emu2" "$dir/ctrl"
    step "faults: $name ($FAULT_CLOCK clock): SIGKILL after $after_fb FIN_FB, restart $down s later (kill=$dokill)"
    fault_emu_start "$dir" emu
    EMU_PID=$!
    fault_emu_wait "$dir" emu
    fault_candump_start
    # shellcheck disable=SC2086
    ( timeout $((fd + FAULT_SLACK)) "$IP" netns exec "$NS_CTRL" "$BENCH" run "$FAULT_SCENARIO" --bus vxcan0 \
        --side controller --duration "$fd" --quiet $FCTRL_ARGS $FAULT_CTRL_EXTRA --out "$dir/ctrl" > "$dir/ctrl.stdout" 2>&1
      echo $? > "$dir/ctrl.exit" ) &
    CTRL_PID=$!
    i=0; n=0
    while [ "$n" -lt "$after_fb" ] && [ "$i" -lt 600 ] && [ ! -f "$dir/ctrl.exit" ]; do
        sleep 0.1; i=$((i + 1)); n="$(grep -c ' 181#' "$CAPTURE")"
    done
    echo "$(uptime_s) fin_fb_seen $n" >> "$dir/kill.txt"
    if [ "$dokill" = 1 ]; then
        kill -KILL "$(cat "$dir/emu.pid")" 2>/dev/null
        wait "$EMU_PID" 2>/dev/null
        echo "$(uptime_s) killed $(grep -c ' 181#' "$CAPTURE")" >> "$dir/kill.txt"
        sleep "$down"
        echo "$(uptime_s) restarting $(grep -c ' 181#' "$CAPTURE")" >> "$dir/kill.txt"
        fault_emu_start "$dir" emu2
        EMU2_PID=$!
    fi
    wait "$CTRL_PID"
    if [ "$dokill" = 1 ]; then
        fault_emu_stop "$dir" emu2; wait "$EMU2_PID" 2>/dev/null
    else
        fault_emu_stop "$dir" emu; wait "$EMU_PID" 2>/dev/null
    fi
    fault_capture_done "$dir"
}
if [ "${FAULTS:-0}" = 1 ]; then
    mkdir -p "$OUT/faults"
    FAULT_CTRL_EXTRA=""
    if [ "$FAULT_CLOCK" = sync ]; then
        FD="${FAULT_D:-2}"
        CASES="drop-10pct drop-burst-20 corrupt emulator-killed"
        # 3 s: each lost frame costs a window, so 1 s held only ≈ 5 drops.
        fault_case drop-10pct "$FD" "drop:p=0.1@1+3"
        fault_case drop-burst-20 "$FD" "drop:burst=20,id=0x181,dir=rx@1"
        fault_case corrupt "$FD" "corrupt:id=0x182,dir=rx@1+2"
        kill_case "${FAULT_KILL_D:-3}" 500 1.5
    else
        FD="${FAULT_D:-4}"
        CASES="drop-10pct drop-burst-200 corrupt emulator-killed"
        fault_case drop-10pct "$FD" "drop:p=0.1@1+1"
        fault_case drop-burst-200 "$FD" "drop:burst=200,id=0x181,dir=rx@1"
        fault_case corrupt "$FD" "corrupt:id=0x182,dir=rx@1+0.5"
        kill_case "${FAULT_KILL_D:-10}" 500 1
    fi
    # FAULT_CONTROLS=1: negative controls, each expected to FAIL its gates
    # (check_vcan_faults.py passes a control only when its gate failed for the
    # expected reason): the burst with the detection disabled
    # ($FAULT_SCENARIO_NODETECT: sensor_timeout_cycles = 10^6, run.sh writes it), and the kill case without the kill.
    if [ "${FAULT_CONTROLS:-0}" = 1 ]; then
        fs="$FAULT_SCENARIO"; FAULT_SCENARIO="$FAULT_SCENARIO_NODETECT"
        fault_case control-burst-undetected "$FD" "drop:burst=20,id=0x181,dir=rx@1"
        FAULT_SCENARIO="$fs"
        kill_case "${FAULT_KILL_D:-3}" 500 1.5 control-not-killed 0
        CASES="$CASES control-burst-undetected control-not-killed"
    fi
    printf 'clock=%s\nwindow_ms=%s\nrelease_ms=%s\ncases=%s\n' "$FAULT_CLOCK" "$FAULT_WINDOW_MS" "$FAULT_RELEASE_MS" "$CASES" > "$OUT/faults/campaign.txt"
fi

# IDENTIFY (guest.env): `bench identify` over kernel vcan, one process with
# both sides on one vcan interface (each side's socket sees the other's frames).
if [ -n "${IDENTIFY:-}" ]; then
    "$IP" link add dev "$VCAN" type vcan || fail "ip link add $VCAN type vcan"
    "$IP" link set "$VCAN" up || fail "ip link set $VCAN up"
    step "identify: $IDENTIFY_ARGS on $VCAN"
    # shellcheck disable=SC2086
    timeout 600 $RT "$BENCH" identify "$IDENTIFY" --bus "$VCAN" --quiet $IDENTIFY_ARGS \
        --out "$OUT/identify" > "$OUT/identify.stdout" 2>&1
    echo $? > "$OUT/identify.exit"
    step "identify exited $(cat "$OUT/identify.exit")"
    tail -n 12 "$OUT/identify.stdout"
    "$IP" link del "$VCAN"
fi
step "done"
exit 0
