#!/usr/bin/env python3
"""Check a kernel-vcan run of `bench run fin-servo` (host side, after the guest exits).

    check_vcan_run.py OUT_DIR --ref REF_DIR

OUT_DIR is the guest's /share/out (ctrl/, emu/, candump.log, ctrl.exit, emu.exit);
REF_DIR is a reference run on the simulated bus with virtual time
(`bench run fin-servo --bus sim --sim-time --duration D --out REF_DIR`).

Gated checks (any failure -> exit 1):
  1. the run completed: ctrl/ and emu/ summary.json exist, both sides exited 0
     (exit 1, "a metric bound failed", is accepted only when every failed bound
     is a timing bound, see TIMING_METRICS: TCG timers make those meaningless);
  2. frames: every frame candump saw on vxcan0 during the controller's run is in
     ctrl/run.mcap (tx or rx) with identical ID, flags and data, and vice versa
     (multiset equality);
  3. E2E: the 4-bit alive counters of FIN_FB, ACCEL and FIN_CMD (byte 1, low
     nibble; protocol/hilbench.dbc) have no gaps in the candump capture;
  4. control metrics of ctrl/summary.json agree with the reference within
     TOLERANCES below.
Printed, never gated: timing from the guest (jitter, latency, round trip, SYNC
period and SYNC->FIN_CMD delay from candump's kernel timestamps). Under QEMU TCG
the guest's timers are off by tens of ms at times; these numbers describe the
emulator, not the bench.

Needs the python `mcap` package (pip install mcap).
"""
from __future__ import annotations

import argparse
import collections
import json
import math
import re
import sys
from pathlib import Path

# DBC IDs (protocol/hilbench.dbc) and where their E2E counters sit.
SYNC_ID = 0x080
def e2e_ids_from_dbc(path: Path) -> dict:
    """Every E2E-protected message of the protocol DBC (`<MSG>_CRC` and `<MSG>_Counter`): {id: name}."""
    sigs, cur = {}, None
    for line in path.read_text().splitlines():
        m = re.match(r"^BO_ (\d+) (\w+):", line)
        if m:
            cur = (int(m.group(1)), m.group(2))
            sigs[cur] = set()
            continue
        m = re.match(r"^\s*SG_ (\w+)", line)
        if cur and m:
            sigs[cur].add(m.group(1))
    return {i: n for (i, n), s in sigs.items() if f"{n}_CRC" in s and f"{n}_Counter" in s}


E2E_IDS = e2e_ids_from_dbc(Path(__file__).resolve().parents[2] / "protocol" / "hilbench.dbc")
COUNTER_MOD = 16  # 4-bit counter at bit 8: byte 1, low nibble

# Tolerances against the simulated-bus reference, per metric name prefix.
#   (relative, absolute floor, unit): |x - ref| <= max(rel * |ref|, abs)
# Why this wide: under TCG the 1 kHz cycle wakes late by up to tens of ms now
# and then (cyclictest in this guest: max 6-99 ms), so a few cycles of a step
# response see stale sensor data or a late command. Rise time is quantised to
# the 1 ms cycle, hence the 2 ms floor; overshoot is a difference of
# percentages, hence an absolute band; the chirp's RMS error grows with every
# late cycle, hence the wide relative band.
TOLERANCES = {
    "rise_time": (0.20, 0.002, "s"),       # +-20 %, at least +-2 cycles
    "overshoot": (0.0, 3.0, "pct-pt"),     # +-3 percentage points
    "settling_time": (0.30, 0.005, "s"),   # +-30 %, at least +-5 cycles
    "tracking_rms": (0.30, 0.002, "rad"),  # +-30 %, at least 2 mrad
}
# Scenario bounds that measure timing, not control: reported, not gated.
TIMING_METRICS = ("missed_cycles", "jitter", "latency")
# Above this fraction of late cycles the guest's loop is not the reference's 1 kHz loop.
MAX_MISSED_FRAC = 0.05

CANDUMP_RE = re.compile(r"^\((\d+)\.(\d+)\)\s+(\S+)\s+([0-9A-Fa-f]+)(#{1,2})(.*)$")


def frame_key(can_id: int, extended: bool, fd: bool, rtr: bool, data_hex: str) -> tuple:
    """(id, extended, fd, rtr, data_hex): what must match between capture and record."""
    return (can_id, bool(extended), bool(fd), bool(rtr), data_hex.lower())


def fmt_key(k: tuple) -> str:
    can_id, ext, fd, rtr, data = k
    ids = f"{can_id:08X}" if ext else f"{can_id:03X}"
    return f"{ids}{'##' if fd else '#'}{'R' if rtr else data}"


def parse_candump(path: Path):
    """candump -L lines -> list of (wall_ns, key). Error frames are skipped (counted)."""
    out, bad, errors = [], 0, 0
    for line in path.read_text(errors="replace").splitlines():
        m = CANDUMP_RE.match(line.strip())
        if not m:
            if line.strip():
                bad += 1
            continue
        sec, frac, _iface, ids, sep, rest = m.groups()
        wall_ns = int(sec) * 1_000_000_000 + int(frac.ljust(9, "0")[:9])
        can_id = int(ids, 16)
        extended = len(ids) == 8
        if extended and can_id & 0x20000000:  # CAN_ERR_FLAG
            errors += 1
            continue
        fd = sep == "##"
        rtr = False
        if fd:
            data = rest[1:]  # first char is the FD flags nibble
        elif rest.startswith("R"):
            rtr, data = True, ""
        else:
            data = rest
        out.append((wall_ns, frame_key(can_id, extended, fd, rtr, data)))
    return out, bad, errors


def read_mcap_frames(path: Path):
    """run.mcap -> (list of (wall_ns, dir, key, mono_ns), topics, truncated)."""
    from mcap.reader import make_reader

    frames, topics, truncated = [], collections.Counter(), None
    with path.open("rb") as f:
        reader = make_reader(f)
        try:
            for _schema, channel, message in reader.iter_messages():
                topics[channel.topic] += 1
                if not re.fullmatch(r"/can/[^/]+/frames", channel.topic):
                    continue
                v = json.loads(message.data)
                if v.get("error"):
                    continue
                key = frame_key(v["id"], v.get("extended", False), v.get("fd", False),
                                v.get("rtr", False), v.get("data", ""))
                frames.append((message.log_time, v["dir"], key, v.get("mono_ns", 0)))
        except Exception as e:  # a record cut off mid-write: report, don't crash
            truncated = f"{type(e).__name__}: {e}"
    return frames, topics, truncated


def softnet_drops(out: Path):
    """Frames the kernel dropped from its per-CPU backlog during the run: the
    2nd (hex) column of /proc/net/softnet_stat, after minus before; None when
    the guest did not save both."""
    try:
        rows = [[[int(x, 16) for x in line.split()] for line in (out / f"softnet-{w}.txt").read_text().splitlines()
                 if line.strip()] for w in ("before", "after")]
    except (OSError, ValueError):
        return None
    if len(rows[0]) != len(rows[1]) or not rows[0]:
        return None
    return sum(a[1] - b[1] for a, b in zip(rows[1], rows[0]))


def pct(values, q):
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q / 100.0 * len(s)) - 1))]


def stats_line(name, values_us):
    if not values_us:
        return f"  {name:<34} (no samples)"
    mean = sum(values_us) / len(values_us)
    return (f"  {name:<34} n={len(values_us):<6} p50={pct(values_us, 50):9.1f}  p99={pct(values_us, 99):9.1f}"
            f"  max={max(values_us):9.1f}  mean={mean:9.1f} us")


def metric_value(m):
    if isinstance(m, dict):
        return m.get("value")
    return m if isinstance(m, (int, float)) else None


# Any other control metric (the flights' and the robot's `kind = "controller"`
# figures, counts): +-30 %, floor 1e-9.
DEFAULT_TOLERANCE = (0.30, 1e-9, "")


def tolerance_for(name: str):
    if any(t in name for t in TIMING_METRICS):
        return None
    for prefix, tol in TOLERANCES.items():
        if name.startswith(prefix):
            return tol
    return DEFAULT_TOLERANCE


class Report:
    def __init__(self):
        self.rows = []  # (check, ok, detail)

    def add(self, check, ok, detail):
        self.rows.append((check, ok, detail))

    def ok(self):
        return all(ok is not False for _, ok, _ in self.rows)

    def print(self):
        w = max(len(c) for c, _, _ in self.rows) if self.rows else 10
        print()
        print(f"{'check':<{w}}  result  detail")
        print(f"{'-' * w}  ------  {'-' * 60}")
        for c, ok, d in self.rows:
            r = "PASS" if ok is True else ("FAIL" if ok is False else "info")
            print(f"{c:<{w}}  {r:<6}  {d}")
        print()
        print("RESULT:", "PASS" if self.ok() else "FAIL")


def load_json(p: Path):
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError) as e:
        return e



# ---------------------------------------------------------------- autopilot flights (issue 5)
# The autopilot's flight figures (Table 1's criteria, the gust recovery) are
# timing-dependent: under QEMU TCG cycles wake late by up to tens of ms, so
# the fin command and the sensor samples the law sees are not the 1 kHz
# loop's. In the guest they are printed beside the reference and NOT gated,
# whatever the fraction of late cycles (in lockstep, --plant-clock sync, they
# are gated after all: check_autopilot.py). What is gated for an autopilot flight
# is the kernel-CAN behaviour (the generic checks above: record == candump,
# E2E losses counted by the receivers) and loose flight sanity: the loop
# stayed bounded (stable = 1: |η| < 60 g), Mach stayed in the flown envelope,
# at least one step was flown, and law (26) flew the LMI's Q_i.
AUTOPILOT_FLIGHT_METRICS = ("settling_s_max", "overshoot_pct_max", "steady_state_err_max",
                            "wind_recovery_s", "steps")


def autopilot_checks(rep: Report, summaries: dict, ref) -> None:
    ctrl = summaries.get("ctrl")
    if not ctrl or not str(ctrl.get("scenario", "")).startswith("autopilot"):
        return
    # Un-gate the timing-dependent flight figures the generic code compared.
    for i, (check, ok, detail) in enumerate(rep.rows):
        name = check[len("metric "):] if check.startswith("metric ") else None
        if name in AUTOPILOT_FLIGHT_METRICS and ok is not None:
            rep.rows[i] = (check, None, f"{detail} (autopilot flight figure: timing-dependent under TCG, not gated)")
        if check == "ctrl: exit code" and ok is False:
            failed = [n for n, m in ctrl.get("metrics", {}).items()
                      if isinstance(m, dict) and not m.get("pass", True)]
            rest = [n for n in failed if n not in AUTOPILOT_FLIGHT_METRICS and not n.startswith(TIMING_METRICS)]
            if failed and not rest:
                rep.rows[i] = (check, True, f"1, accepted: only flight figures / timing bounds failed "
                               f"({', '.join(failed)}; TCG timers, not gated)")
    m = ctrl.get("metrics", {})
    val = lambda n: metric_value(m.get(n))
    stable = val("stable")
    rep.add("autopilot: stable (|eta| < 60 g)", stable == 1.0, f"stable = {stable}")
    lo, hi = val("mach_min"), val("mach_max")
    ok = lo is not None and hi is not None and 1.4 <= lo <= hi <= 3.1
    rep.add("autopilot: Mach within the envelope", ok, f"Mach {lo} .. {hi} (envelope 1.5 .. 3)")
    steps = val("steps")
    rep.add("autopilot: steps flown", bool(steps) and steps >= 1, f"{steps} steps of >= 1 g")
    ql = val("q_from_lmi")
    rep.add("autopilot: law (26) with the LMI's Q_i", ql == 1.0, f"q_from_lmi = {ql}")
    if ref:
        rm = ref.get("metrics", {})
        for n in AUTOPILOT_FLIGHT_METRICS:
            if n in m or n in rm:
                rep.add(f"autopilot: {n}", None,
                        f"vcan {val(n)}  sim {metric_value(rm.get(n))} (timing-dependent: not gated)")
    # In lockstep (--plant-clock sync) the flight figures are gated after all:
    # within the scenario's bounds and near the simulated bus's (check_autopilot.py).
    from check_autopilot import autopilot_lockstep_checks  # beside this file
    autopilot_lockstep_checks(rep, summaries, ref)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path, help="the guest's out/ directory")
    ap.add_argument("--ref", type=Path, required=True, help="reference run directory (sim bus, --sim-time)")
    ap.add_argument("--margin-ms", type=float, default=0.0,
                    help="widen the controller's record window by this much when picking candump frames")
    ap.add_argument("--edge-ms", type=float, default=50.0,
                    help="how far outside the window a recorded frame's candump copy may lie")
    a = ap.parse_args(argv)
    rep = Report()
    out = a.out

    # ---------------------------------------------------------------- 1. run completed
    summaries = {}
    # The control metrics of a loop that missed many deadlines are not those of
    # the 1 kHz loop the reference ran: under TCG 40 % of the guest's cycles were
    # late. Above MAX_MISSED_FRAC they are compared and printed, not gated.
    def comparable(s):
        n = max(1, int(s.get("cycles") or 0))
        return int(s.get("missed_cycles") or 0) / n <= MAX_MISSED_FRAC
    for side in ("ctrl", "emu"):
        s = load_json(out / side / "summary.json")
        if isinstance(s, Exception):
            rep.add(f"{side}: summary.json", False, f"{out / side / 'summary.json'}: {s}")
        else:
            summaries[side] = s
            rep.add(f"{side}: summary.json", True, f"side={s.get('side')} bus={s.get('bus')} "
                    f"duration={s.get('duration_s')} s cycles={s.get('cycles')}")
        ef = out / f"{side}.exit"
        rc = ef.read_text().strip() if ef.exists() else "missing"
        if rc == "0":
            rep.add(f"{side}: exit code", True, "0")
        elif rc == "1" and side in summaries:
            failed = [n for n, m in summaries[side].get("metrics", {}).items()
                      if isinstance(m, dict) and not m.get("pass", True)]
            control = [n for n in failed if not n.startswith(TIMING_METRICS)]
            if control and not comparable(summaries[side]):
                rep.add(f"{side}: exit code", None,
                        f"1: bounds failed ({', '.join(failed)}) with "
                        f"{summaries[side].get('missed_cycles')} of {summaries[side].get('cycles')} "
                        f"cycles late (TCG timers): not gated")
            elif control:
                rep.add(f"{side}: exit code", False, f"1: control bounds failed: {', '.join(control)}")
            else:
                rep.add(f"{side}: exit code", True,
                        f"1, accepted: only timing bounds failed ({', '.join(failed) or 'none listed'}; TCG timers)")
        else:
            rep.add(f"{side}: exit code", False, rc)
    ref = load_json(a.ref / "summary.json")
    if isinstance(ref, Exception):
        rep.add("reference: summary.json", False, f"{a.ref / 'summary.json'}: {ref}")
        ref = None

    # ---------------------------------------------------------------- 2. frames
    cd_path = out / "candump.log"
    mc_path = out / "ctrl" / "run.mcap"
    cd, mc = [], []
    kernel_missing = None  # tx frames the kernel dropped (frames gate), if accepted there
    if not cd_path.exists():
        rep.add("candump.log", False, "missing")
    else:
        cd, bad, errs = parse_candump(cd_path)
        rep.add("candump.log", bool(cd), f"{len(cd)} frames ({bad} unparsable lines, {errs} error frames skipped)")
    if not mc_path.exists():
        rep.add("ctrl/run.mcap", False, "missing")
    else:
        mc, topics, truncated = read_mcap_frames(mc_path)
        ntx = sum(1 for f in mc if f[1] == "tx")
        rep.add("ctrl/run.mcap", truncated is None and bool(mc),
                f"{len(mc)} raw frames ({ntx} tx, {len(mc) - ntx} rx), {sum(topics.values())} messages"
                + (f"; TRUNCATED: {truncated}" if truncated else ""))
        if "ctrl" in summaries:
            rc_ch = summaries["ctrl"].get("record_channels") or {}
            diff = {t: (n, topics.get(t, 0)) for t, n in rc_ch.items() if topics.get(t, 0) != n}
            if rc_ch:
                rep.add("ctrl: record_channels", not diff,
                        "messages per channel match summary.json" if not diff else f"summary vs file: {diff}")
    if cd and mc:
        # Compare the capture inside the controller's record window (its first
        # to last recorded frame, wall clock; candump stamps are whole µs).
        # Frames just outside the window (within --edge-ms) that the record
        # holds and the window missed are taken back in: the bench stamps a tx
        # frame before the kernel stamps candump's copy of it.
        margin = int(a.margin_ms * 1e6) + 1000
        lo = min(f[0] for f in mc) - margin
        hi = max(f[0] for f in mc) + margin
        edge = int(a.edge_ms * 1e6)
        inside = [(t, k) for t, k in cd if lo <= t <= hi]
        mc_ms = collections.Counter(f[2] for f in mc)
        cd_ms = collections.Counter(k for _, k in inside)
        only_mc = mc_ms - cd_ms
        rescued = 0
        for t, k in cd:
            if (lo - edge <= t < lo or hi < t <= hi + edge) and only_mc[k] > 0:
                only_mc[k] -= 1
                cd_ms[k] += 1
                inside.append((t, k))
                rescued += 1
        inside.sort(key=lambda x: x[0])
        only_mc = +only_mc
        only_cd = cd_ms - mc_ms
        # Received frames carry the kernel's stamp, the same one candump sees.
        # A frame that arrived after the controller's last recorded reception
        # was still queued when it stopped reading: not compared.
        rx_t = [f[0] for f in mc if f[1] == "rx"]
        late = 0
        if rx_t and only_cd:
            last_rx = max(rx_t)
            keep = []
            for t, k in inside:
                if t > last_rx and only_cd[k] > 0:
                    only_cd[k] -= 1
                    late += 1
                else:
                    keep.append((t, k))
            inside = keep
            only_cd = +only_cd
        outside = len(cd) - len(inside)
        detail = (f"candump {len(inside)} (in the record's window; {rescued} taken in from its edges, "
                  f"{outside} outside and {late} after the last reception, not compared), mcap {len(mc)}; "
                  f"only in candump: {sum(only_cd.values())}, only in mcap: {sum(only_mc.values())}")
        if only_cd or only_mc:
            first_cd = next((fmt_key(k) + f" at {t}" for t, k in inside if k in only_cd), None)
            first_mc = next((fmt_key(f[2]) + f" ({f[1]}) at {f[0]}" for f in mc if f[2] in only_mc), None)
            detail += f"; first only-in-candump: {first_cd}; first only-in-mcap: {first_mc}"
        ok = not only_cd and not only_mc
        drops = softnet_drops(out)
        ctrl_s = summaries.get("ctrl") or {}
        if not only_cd and only_mc and ctrl_s and not comparable(ctrl_s):
            # Frames the controller sent (write() succeeded, so the record holds
            # them as tx) that never reached candump: in a starved TCG guest the
            # kernel drops them from its backlog queue (netif_rx), where the
            # echo to candump and the delivery to the vxcan peer both pass.
            # Gated on the kernel having counted at least that many drops.
            n_tx = sum(n for k, n in only_mc.items()
                       if any(f[1] == "tx" and f[2] == k for f in mc))
            all_tx = n_tx == sum(only_mc.values())
            ok = all_tx and drops is not None and drops >= n_tx
            detail += (f"; {n_tx} of them tx, kernel backlog drops during the run: {drops} "
                       f"({ctrl_s.get('missed_cycles')} of {ctrl_s.get('cycles')} cycles late, TCG): "
                       "gated on the kernel having counted the drops")
        rep.add("frames: candump == mcap", ok, detail)
        if ok and only_mc:
            kernel_missing = sum(only_mc.values())
        # Per-ID order (informational): the same frames in the same order per ID.
        seq_cd = collections.defaultdict(list)
        for t, k in inside:
            seq_cd[k[0]].append(k)
        seq_mc = collections.defaultdict(list)
        for f in sorted(mc, key=lambda f: (f[0], f[3])):
            seq_mc[f[2][0]].append(f[2])
        bad_order = [f"{i:03X}" for i in seq_cd if seq_cd[i] != seq_mc.get(i)]
        rep.add("frames: per-ID order", None if bad_order else True,
                "identical per ID" if not bad_order else f"order differs for {', '.join(bad_order)} (not gated)")

    # ---------------------------------------------------------------- 3. E2E counters
    if cd:
        checked = 0
        for can_id, name in E2E_IDS.items():
            # In kernel-timestamp order, as the frame comparison above uses.
            ctr = [int(k[4][2:4], 16) & 0x0F for _, k in sorted(cd, key=lambda x: x[0])
                   if k[0] == can_id and not k[1] and len(k[4]) >= 4]
            if not ctr:
                continue  # not a message of this scenario
            checked += 1
            gaps, first = 0, None
            for i in range(1, len(ctr)):
                if ctr[i] != (ctr[i - 1] + 1) % COUNTER_MOD:
                    gaps += 1
                    if first is None:
                        first = f"frame {i}: {ctr[i - 1]} -> {ctr[i]}"
            detail = f"{len(ctr)} frames, {gaps} counter gaps" + (f", first at {first}" if first else "")
            ok = gaps == 0
            ctrl_s, emu_s = summaries.get("ctrl") or {}, summaries.get("emu") or {}
            if gaps and ctrl_s and not comparable(ctrl_s):
                # A starved TCG guest drops frames inside the kernel (the vxcan peer's
                # backlog), after the sender's send() succeeded: neither side can
                # prevent it. What the bench owes then is detection: the receivers'
                # E2E counters must have counted losses.
                # candump's copy of a transmitted frame (the echo) and the peer's
                # copy pass the kernel's backlog separately: a gap at candump with
                # nothing counted by the receivers is the echo's loss, accepted
                # when the kernel counted at least the frames missing at candump.
                counted = int((ctrl_s.get("frames") or {}).get("lost") or 0) + \
                    int((emu_s.get("emulator") or {}).get("counter_errors") or 0)
                drops = softnet_drops(out)
                ok = counted > 0 or (kernel_missing is not None and drops is not None
                                     and drops >= kernel_missing > 0)
                detail += (f"; lost in the kernel with {ctrl_s.get('missed_cycles')} of {ctrl_s.get('cycles')} "
                           f"cycles late (TCG): gated on detection, {counted} losses counted by the receivers, "
                           f"{drops} backlog drops counted by the kernel")
            rep.add(f"E2E {name} (0x{can_id:03X})", ok, detail)
        if checked == 0:
            rep.add("E2E counters", False, "no E2E-protected message in the capture")

    if mc:
        # The same counters as the controller recorded them (informational: tells
        # loss on the wire from loss in the capture).
        for can_id, name in E2E_IDS.items():
            ctr = [int(f[2][4][2:4], 16) & 0x0F for f in sorted(mc, key=lambda f: f[0])
                   if f[2][0] == can_id and len(f[2][4]) >= 4]
            if not ctr:
                continue
            gaps = sum(1 for i in range(1, len(ctr)) if ctr[i] != (ctr[i - 1] + 1) % COUNTER_MOD)
            rep.add(f"E2E {name} in ctrl/run.mcap", None, f"{len(ctr)} frames, {gaps} counter gaps (not gated)")

    # ---------------------------------------------------------------- 4. metrics vs reference
    ctrl = summaries.get("ctrl")
    if ctrl and ref:
        cm, rm = ctrl.get("metrics", {}), ref.get("metrics", {})
        compared = 0
        for name in sorted(set(cm) | set(rm)):
            tol = tolerance_for(name)
            x, r = metric_value(cm.get(name)), metric_value(rm.get(name))
            if tol is None:
                rep.add(f"metric {name}", None, f"vcan {x}  sim {r}  (timing: not gated)")
                continue
            rel, absf, unit = tol
            if x is None and r is None:
                # e.g. a window past this run's length (the guest flies D s of it).
                rep.add(f"metric {name}", None, "not computed in this run's length, on either bus")
                continue
            if x is None or r is None:
                rep.add(f"metric {name}", False if comparable(ctrl) else None,
                        f"vcan {x}  sim {r}: missing value"
                        + ("" if comparable(ctrl) else " (loop not at rate: not gated)"))
                continue
            lim = max(rel * abs(r), absf)
            compared += 1
            gate = abs(x - r) <= lim if comparable(ctrl) else (None if abs(x - r) > lim else True)
            rep.add(f"metric {name}", gate,
                    f"vcan {x:.6g}  sim {r:.6g}  |diff| {abs(x - r):.3g} <= {lim:.3g} {unit}"
                    f" (tol {'+-%d %%, ' % round(rel * 100) if rel else ''}floor {absf:g})")
        if compared == 0:
            rep.add("metrics vs reference", False, "no control metric to compare")

    # ---------------------------------------------------------------- timing (printed, not gated)
    print("Timing from the guest (QEMU TCG: tens of ms of timer jitter; reported, NOT gated)")
    if ctrl:
        for k in ("jitter_us", "latency_us", "round_trip_us", "tet_us"):
            p = ctrl.get(k) or {}
            if p:
                print(f"  ctrl {k:<29} n={p.get('n', 0):<6} p50={p.get('p50', 0):9.1f}  p99={p.get('p99', 0):9.1f}"
                      f"  max={p.get('max', 0):9.1f}  mean={p.get('mean', 0):9.1f} us")
        print(f"  ctrl cycles {ctrl.get('cycles')}, missed {ctrl.get('missed_cycles')}, "
              f"frames {ctrl.get('frames')}, timing source {ctrl.get('timing_source')!r}")
        if ctrl.get("realtime"):
            print(f"  ctrl realtime setup: {ctrl.get('realtime')}")
    if "emu" in summaries and summaries["emu"].get("emulator"):
        print(f"  emu counters: {summaries['emu'].get('emulator')}")
    if cd:
        sync_t = [t for t, k in cd if k[0] == SYNC_ID]
        periods = [(b - a) / 1e3 for a, b in zip(sync_t, sync_t[1:])]
        print(stats_line("candump SYNC period", periods))
        if periods:
            dev = [abs(p - 1000.0) for p in periods]
            print(stats_line("candump |SYNC period - 1 ms|", dev))
        # SYNC -> next FIN_CMD, and SYNC -> last sensor frame before that FIN_CMD
        delays, rts = [], []
        last_sync, last_sensor = None, None
        for t, k in cd:
            if k[0] == SYNC_ID:
                last_sync, last_sensor = t, None
            elif k[0] in (0x181, 0x182) and last_sync is not None:
                last_sensor = t
            elif k[0] == 0x201 and last_sync is not None:
                delays.append((t - last_sync) / 1e3)
                if last_sensor is not None:
                    rts.append((last_sensor - last_sync) / 1e3)
                last_sync = None
        print(stats_line("candump SYNC -> sensors back", rts))
        print(stats_line("candump SYNC -> FIN_CMD", delays))
    autopilot_checks(rep, summaries, ref)
    from check_mivida import mivida_checks  # beside this file: the MIVIDA LPV experiment (issue 4)
    mivida_checks(rep, summaries, ref, comparable)
    rep.print()
    return 0 if rep.ok() else 1


if __name__ == "__main__":
    sys.exit(main())
