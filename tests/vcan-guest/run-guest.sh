#!/usr/bin/env bash
# Boot the vcan guest on SHARE_DIR and run /share/GUEST_SCRIPT inside it.
#
#   run-guest.sh SHARE_DIR GUEST_SCRIPT
#
# GUEST_SCRIPT is a path relative to SHARE_DIR (copy it there first, or pass
# an absolute path to a file outside and it is copied in). The guest writes
# the script's exit code to SHARE_DIR/result and powers off; this script exits
# with that code. The serial console goes to SHARE_DIR/console.log and is
# printed when the run fails.
#
# Env:
#   HILBENCH_ACCEL    auto (default) | tcg | kvm. auto uses KVM only when a
#                     quick probe says it works (real vmx/svm, not kvm_pvm,
#                     and the kernel reaches /init within the probe time);
#                     otherwise TCG.
#   HILBENCH_GUEST_TIMEOUT  hard timeout in seconds (default 1500)
#   HILBENCH_GUEST_MEM / HILBENCH_GUEST_SMP  (default 512 / 2)
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
log() { printf '[run-guest] %s\n' "$*" >&2; }

[ $# -eq 2 ] || { echo "usage: $0 SHARE_DIR GUEST_SCRIPT" >&2; exit 2; }
SHARE="$(cd "$1" && pwd)"
SCRIPT="$2"
if [ -f "$SCRIPT" ] && [[ "$SCRIPT" = /* ]] && [[ "$SCRIPT" != "$SHARE"/* ]]; then
    cp "$SCRIPT" "$SHARE/$(basename "$SCRIPT")"
    SCRIPT="$(basename "$SCRIPT")"
fi
SCRIPT="${SCRIPT#"$SHARE"/}"
[ -f "$SHARE/$SCRIPT" ] || { log "no $SHARE/$SCRIPT"; exit 2; }
case "$SCRIPT" in *[[:space:]]*) log "script path must not contain spaces"; exit 2 ;; esac

TIMEOUT="${HILBENCH_GUEST_TIMEOUT:-1500}"
MEM="${HILBENCH_GUEST_MEM:-512}"
SMP="${HILBENCH_GUEST_SMP:-2}"
CONSOLE="$SHARE/console.log"

# Build (or find in the cache) the kernel and initramfs.
eval "$("$HERE/build-guest.sh" | grep -E '^(KERNEL|INITRD)=')"

kvm_plausible() {
    [ -r /dev/kvm ] && [ -w /dev/kvm ] || return 1
    # kvm_pvm answers the KVM API but hangs a stock kernel in its decompressor.
    [ -d /sys/module/kvm_pvm ] && return 1
    grep -qwE 'vmx|svm' /proc/cpuinfo || return 1
    return 0
}

# boot ACCEL_ARGS... ; runs qemu under the hard timeout, returns qemu's status
QEMU_PID=""
cleanup() { [ -n "$QEMU_PID" ] && kill "$QEMU_PID" 2>/dev/null || true; }
trap cleanup EXIT
trap 'cleanup; exit 130' INT TERM

boot() {
    local limit="$1"; shift
    rm -f "$SHARE/result" "$CONSOLE"
    timeout --kill-after=10 "$limit" qemu-system-x86_64 "$@" -m "$MEM" -smp "$SMP" \
        -nodefaults -display none -no-reboot -monitor none -net none \
        -serial "file:$CONSOLE" \
        -kernel "$KERNEL" -initrd "$INITRD" \
        -append "console=ttyS0 panic=-1 loglevel=4 quiet hilbench.script=$SCRIPT" \
        -virtfs "local,path=$SHARE,mount_tag=host0,security_model=none" &
    QEMU_PID=$!
}

ACCEL="${HILBENCH_ACCEL:-auto}"
t0=$(date +%s.%N)
used=""
if [ "$ACCEL" = kvm ] || { [ "$ACCEL" = auto ] && kvm_plausible; }; then
    log "trying KVM"
    boot "$TIMEOUT" -accel kvm -cpu host
    # Probe: /init must announce itself within 30 s, or KVM is not usable here.
    for _ in $(seq 1 60); do
        grep -q 'hilbench-init: up' "$CONSOLE" 2>/dev/null && break
        kill -0 "$QEMU_PID" 2>/dev/null || break
        sleep 0.5
    done
    if grep -q 'hilbench-init: up' "$CONSOLE" 2>/dev/null; then
        used=kvm
    else
        log "KVM did not reach /init within 30 s; falling back to TCG"
        kill "$QEMU_PID" 2>/dev/null || true
        wait "$QEMU_PID" 2>/dev/null || true
        QEMU_PID=""
        [ "$ACCEL" = kvm ] && { log "HILBENCH_ACCEL=kvm and KVM failed"; exit 1; }
    fi
fi
if [ -z "$used" ]; then
    used=tcg
    t0=$(date +%s.%N)
    boot "$TIMEOUT" -accel tcg,thread=multi -cpu max
fi
log "qemu ($used) started, timeout ${TIMEOUT} s, console: $CONSOLE"

# Report when the guest script starts (boot-to-script time), then wait.
(
    while kill -0 "$QEMU_PID" 2>/dev/null; do
        if grep -q 'hilbench-init: running' "$CONSOLE" 2>/dev/null; then
            awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN{printf "[run-guest] guest script started %.1f s after qemu\n", b-a}' >&2
            break
        fi
        sleep 0.25
    done
) &
watcher=$!
set +e
wait "$QEMU_PID"
qrc=$?
set -e
QEMU_PID=""
kill "$watcher" 2>/dev/null || true
wait "$watcher" 2>/dev/null || true
wall=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}')

if [ "$qrc" -eq 124 ] || [ "$qrc" -eq 137 ]; then
    log "TIMEOUT: guest did not power off within ${TIMEOUT} s"
    rc=124
elif [ ! -f "$SHARE/result" ]; then
    log "guest wrote no result (qemu exited $qrc)"
    rc=125
else
    rc="$(tr -dc '0-9' < "$SHARE/result")"
    rc="${rc:-125}"
fi
log "guest finished in $wall s wall ($used), script exit code $rc"
if [ "$rc" -ne 0 ]; then
    echo "----- guest console ($CONSOLE) -----" >&2
    cat "$CONSOLE" >&2 || true
    echo "----- end of guest console -----" >&2
fi
exit "$rc"
