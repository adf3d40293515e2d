#!/usr/bin/env python3
"""Judge the guest's fault campaign over kernel vcan (guest-test.sh, FAULTS=1).

    check_vcan_faults.py OUT/faults

Each case directory holds ctrl/run.mcap (the controller's record), candump.log
(the independent capture on vxcan0) and the bench's exit codes; campaign.txt
names the plant clock (`sync`: lockstep, the default; `wall`) and the cases.
Faults come from the controller's fault layer (--fault); `emulator-killed` is
the emulator process killed with SIGKILL and started afresh.

Gated (none of these depends on how late TCG's timers wake the cycle):
  - the controller side exited 0 or 1 (1: a metric bound failed; faulted runs fail
    control bounds by design), never 2 or by a signal; on a `sync` campaign, the
    controller ran on the sync plant clock;
  - detected: the fault's own evidence in the record after its first injection
    (E2E loss counts or a deadline miss for drops, an `e2e_error` on 0x182 and
    CRC failures equal to the corruptions injected for `corrupt`, a
    `sensor_timeout` for the burst and the kill);
  - safe state (burst, corrupt, kill): a FIN_CMD with FinEnable = 0 sent after the
    first alarm and before it cleared (the record's decoded FIN_CMD);
  - recovered (burst, corrupt, kill): a `sensor_recovered` after the fault's last own
    alarm, and (kill) FIN_FB frames from the restarted process in candump after the
    gap. The fault's own alarms are those from its first injection (kill: the first
    alarm) to 100 ms after its last injection (kill: after the first FIN_FB of the
    restarted process), as `bench faults` counts them (ALARM_SLACK_NS); alarms
    outside that span (a starved guest's emulators answering late) are printed;
  - kill: the longest FIN_FB gap in candump is >= 0.5 s with >= 100 FIN_FB on
    each side of it, and it begins after every FIN_FB candump had written when
    the SIGKILL went out (kill.txt): the gap is the kill's, not a stall's;
  - frames missing from record = 0: per ID, frames candump saw up to the record's
    last frame minus frames on /can/vxcan0/frames minus received frames a fault
    hid from the node (candump's frames after the record's end: answers to SYNCs
    the starved emulators send after the controller stopped, counted, printed).
Negative controls (`control-*`, guest-test.sh FAULT_CONTROLS=1) are judged as the
case they copy and pass only when it failed for the expected reason (CONTROLS).
Not gated, printed: detection latency in controller cycles (`detected_after_cycles`:
the cycle the fault began in to the alarm's; lockstep: 3 by construction, the
wall clock stretches it on a starved guest), alarms per case, missed and
controller-late cycles, the emulators' plant-clock releases.
"""
import json
import os
import re
import sys

from mcap.reader import make_reader

CANDUMP_RE = re.compile(r"^\((\d+\.\d+)\)\s+(\S+)\s+([0-9A-Fa-f]+)#")
FIN_FB, ACCEL = 0x181, 0x182


ALARM_SLACK_NS = 100_000_000  # bench/src/faults.rs: an alarm this long after the fault is still its own


def read_record(path):
    rec = {"frames": {}, "events": [], "faults": [], "cmds": [], "fb_rx": [], "last_wall_ns": 0, "cycle_mono": []}
    with open(path, "rb") as f:
        for _, ch, m in make_reader(f).iter_messages():
            t = ch.topic
            if t.startswith("/can/") and t.endswith("/frames"):
                v = json.loads(m.data)
                rec["frames"][v["id"]] = rec["frames"].get(v["id"], 0) + 1
                rec["last_wall_ns"] = max(rec["last_wall_ns"], v["wall_ns"])
                if v["id"] == FIN_FB and v["dir"] == "rx":
                    rec["fb_rx"].append(v["wall_ns"])
            elif t.endswith("/decoded/FIN_CMD"):
                v = json.loads(m.data)
                if v.get("dir") == "tx":
                    rec["cmds"].append((m.publish_time, v.get("FinEnable", 1.0)))
            elif t == "/bench/events":
                rec["events"].append(json.loads(m.data))
            elif t == "/bench/cycle":
                rec["cycle_mono"].append(json.loads(m.data)["mono_ns"])
            elif t == "/bench/faults":
                rec["faults"].append(json.loads(m.data))
    return rec


def read_candump(path, until_wall_ns):
    """Frames per ID up to `until_wall_ns` (the record's last frame: answers the
    emulators send after the controller stopped listening cannot be in its
    record), the count after it, and FIN_FB's kernel times."""
    per_id, fb_wall_ns, after = {}, [], 0
    with open(path) as f:
        for line in f:
            m = CANDUMP_RE.match(line)
            if not m:
                continue
            cid = int(m.group(3), 16)
            t_ns = int(m.group(1).replace(".", "")) * 1000
            if t_ns > until_wall_ns:
                after += 1
                continue
            per_id[cid] = per_id.get(cid, 0) + 1
            if cid == FIN_FB:
                fb_wall_ns.append(t_ns)
    return per_id, fb_wall_ns, after


def fault_end_kill(events, dump_fb, rec, first_alarm_mono):
    """End of the kill's own span on the controller's clock: the first FIN_FB
    of the restarted process (the end of candump's longest FIN_FB gap, wall
    time), mapped to mono_ns through a controller event's (wall_ns, mono_ns)."""
    gaps = [(b - a, b) for a, b in zip(dump_fb, dump_fb[1:])]
    ref = next((e for e in events if e["source"] == "controller"), None)
    if not gaps or ref is None:
        return first_alarm_mono
    _, back_wall = max(gaps)
    return back_wall - ref["wall_ns"] + ref["mono_ns"]


def read_campaign(root):
    """campaign.txt (guest-test.sh): clock, window_ms, release_ms, cases."""
    out = {"clock": "wall", "cases": "drop-10pct drop-burst-200 corrupt emulator-killed"}
    try:
        with open(os.path.join(root, "campaign.txt")) as f:
            for line in f:
                k, _, v = line.strip().partition("=")
                if k:
                    out[k] = v
    except OSError:
        pass
    return out


def read_kill(d):
    """kill.txt: `UPTIME fin_fb_seen N`, `UPTIME killed N`, `UPTIME restarting N`
    (N: FIN_FB frames candump had written then)."""
    steps = {}
    try:
        with open(os.path.join(d, "kill.txt")) as f:
            for line in f:
                p = line.split()
                if len(p) >= 2:
                    steps[p[1]] = (float(p[0]), int(p[2]) if len(p) > 2 else None)
    except (OSError, ValueError):
        pass
    return steps


def cycles_between(cycle_mono, a, b):
    """Cycles of the controller from the one running at mono time `a` to the one
    whose wake-up is the last at or before `b`, both counted."""
    return sum(1 for t in cycle_mono if a < t <= b) + 1


def emulator_summary(d, sub):
    try:
        with open(os.path.join(d, sub, "summary.json")) as f:
            return json.load(f).get("emulator", {})
    except (OSError, ValueError):
        return None


# Negative controls (guest-test.sh FAULT_CONTROLS=1): judged as the case they copy,
# they pass only when that case's gates failed for the expected reason.
CONTROLS = {
    "control-burst-undetected": ("drop-burst-20", "no sensor_timeout alarm"),
    "control-not-killed": ("emulator-killed", "no sensor_timeout alarm"),
}


def judge(case, d, campaign=None):
    campaign = campaign or {"clock": "wall"}
    if case in CONTROLS:
        base, expect = CONTROLS[case]
        why, info = judge(base, d, campaign)
        info["control_of"] = base
        info["base_failures"] = why
        if any(expect in w for w in why):
            return [], info
        return [f"negative control: expected '{expect}' among the failures of {base}, got {why or 'a pass'}"], info
    lockstep = campaign.get("clock") == "sync"
    why, info = [], {}
    rc = open(os.path.join(d, "ctrl.exit")).read().strip() if os.path.exists(os.path.join(d, "ctrl.exit")) else "?"
    if rc not in ("0", "1"):
        return [f"controller side exited {rc}"], info
    rec = read_record(os.path.join(d, "ctrl", "run.mcap"))
    summ = json.load(open(os.path.join(d, "ctrl", "summary.json")))
    dump, dump_fb, after = read_candump(os.path.join(d, "candump.log"), rec["last_wall_ns"])
    info["candump_after_record_end"] = after
    ev = rec["events"]
    ctrl = [e for e in ev if e["source"] == "controller"]
    alarms = [e["mono_ns"] for e in ctrl if e["kind"] == "sensor_timeout"]
    recov = [e["mono_ns"] for e in ctrl if e["kind"] == "sensor_recovered"]
    injections = [x for x in rec["faults"] if x["action"] not in ("window-begin", "window-end", "released")]
    first = min((x["mono_ns"] for x in injections), default=None)
    # Frames missing from the record (one-sided: the record may hold frames the
    # starved guest's kernel dropped after write(), check_vcan_run.py's business).
    hidden = {}
    for x in rec["faults"]:
        if x.get("dir") == "rx" and x["action"] in ("dropped", "suppressed"):
            hidden[x["id"]] = hidden.get(x["id"], 0) + 1
    missing = {cid: n - rec["frames"].get(cid, 0) - hidden.get(cid, 0) for cid, n in dump.items()}
    missing = {hex(k): v for k, v in missing.items() if v > 0}
    info["plant_clock"] = summ.get("plant_clock")
    for sub in ("emu", "emu2"):
        em = emulator_summary(d, sub)
        if em is not None and "plant_clock_releases" in em:
            info[f"{sub}_plant_clock_releases"] = em["plant_clock_releases"]
    if lockstep and summ.get("plant_clock") != "sync":
        why.append(f"campaign on the sync plant clock, but the controller ran on {summ.get('plant_clock')!r}")
    info.update(
        alarms=len(alarms),
        missed_cycles=summ.get("missed_cycles"),
        controller_late_cycles=summ.get("controller_late_cycles"),
        injected=summ.get("faults_injected"),
        frames_missing_from_record=sum(missing.values()),
    )
    if missing:
        why.append(f"frames in candump missing from the record: {missing}")

    def detected_after(pred):
        t = [e["mono_ns"] for e in ctrl if pred(e) and (first is None or e["mono_ns"] >= first)]
        return min(t) if t else None

    if case == "emulator-killed":
        first = min(alarms) if alarms else None
    elif first is None:
        why.append("no injection recorded on /bench/faults")
    if case.startswith("drop-10pct"):
        lost = summ.get("frames", {}).get("lost", 0)
        t = detected_after(lambda e: e["kind"] in ("deadline_miss", "e2e_error", "sensor_timeout"))
        if lost == 0 and t is None:
            why.append("drops not detected (no E2E loss, no deadline miss)")
    if case == "corrupt":
        crc = summ.get("drivers", {}).get("accel", {}).get("crc_errors", 0)
        n = summ.get("faults_injected", {}).get("corrupt", 0)
        info["crc_errors"] = crc
        if n == 0 or crc != n:
            why.append(f"{n} corruptions injected, {crc} CRC failures counted")
        if detected_after(lambda e: e["kind"] == "e2e_error" and e["code"] == ACCEL) is None:
            why.append("no e2e_error event for 0x182")
    if case.startswith("drop-burst-") or case in ("corrupt", "emulator-killed"):
        # The fault's own span, on the controller's clock (mono_ns).
        start = first if first is not None else 0
        if case == "emulator-killed":
            end = fault_end_kill(ev, dump_fb, rec, start)
        else:
            end = max(x["mono_ns"] for x in injections) if injections else start
        own = [t for t in alarms if t + 1_000_000 >= start and t <= end + ALARM_SLACK_NS]
        info["alarms_own"] = len(own)
        info["alarms_outside_fault"] = len(alarms) - len(own)
        if not own:
            # E.g. an alarm of the starved guest still standing when the fault began:
            # the fault's own detection and safe state cannot be shown then.
            standing = [t for t in alarms if t < start and not any(t < r < start for r in recov)]
            why.append("no sensor_timeout alarm of the fault's own" + (" (an earlier alarm still stood)" if standing else ""))
        else:
            a = min(own)
            if first is not None and case != "emulator-killed":
                info["detected_after_cycles"] = cycles_between(rec["cycle_mono"], first, a)
            clear = min((r for r in recov if r > a), default=None)
            safe = [t for t, en in rec["cmds"] if t >= a and (clear is None or t <= clear) and en == 0.0]
            if not safe:
                why.append("no FinEnable = 0 command between the alarm and its recovery")
            if not any(r > max(own) for r in recov):
                why.append("did not recover after the fault's last alarm")
    if case == "emulator-killed":
        # The restarted process answers: FIN_FB on the wire after the longest gap.
        gaps = [(b - a, b) for a, b in zip(dump_fb, dump_fb[1:])]
        if not gaps:
            why.append("no FIN_FB in candump")
        else:
            gap, after = max(gaps)
            n_after = sum(1 for t in dump_fb if t >= after)
            info["silence_s"] = round(gap * 1e-9, 3)
            info["fin_fb_after_restart"] = n_after
            n_before = len(dump_fb) - n_after
            info["fin_fb_before_kill"] = n_before
            if gap < 500_000_000 or n_after < 100:
                why.append(f"no restart seen in candump (longest FIN_FB gap {gap * 1e-9:.3f} s, {n_after} frames after it)")
            # The gap is the kill's: it begins after every FIN_FB candump had
            # written when the SIGKILL went out (candump may lag, never lead),
            # and the first process had answered before it.
            ks = read_kill(d)
            seen = ks.get("killed", (None, None))[1]
            if "killed" in ks:
                info["fin_fb_written_at_kill"] = seen
                if seen is not None and n_before < seen:
                    why.append(f"the longest FIN_FB gap begins after FIN_FB #{n_before}, before the kill (candump had {seen})")
                if "restarting" in ks:
                    info["down_s_by_kill_txt"] = round(ks["restarting"][0] - ks["killed"][0], 3)
            if n_before < 100:
                why.append(f"only {n_before} FIN_FB before the gap: the first emulator hardly ran")
            # Detection latency: cycles from the last FIN_FB before the gap to the alarm.
            ref = next((e for e in ev if e["source"] == "controller"), None)
            if own and ref is not None:
                gap_start_mono = after - gap - ref["wall_ns"] + ref["mono_ns"]
                info["detected_after_cycles"] = cycles_between(rec["cycle_mono"], gap_start_mono, min(own)) - 1
    return why, info


def main():
    if len(sys.argv) != 2:
        print(__doc__)
        return 2
    root = sys.argv[1]
    cases = sorted(c for c in os.listdir(root) if os.path.isdir(os.path.join(root, c))) if os.path.isdir(root) else []
    campaign = read_campaign(root)
    expected = set(campaign["cases"].split())
    print(f"fault campaign: {campaign.get('clock')} plant clock" + (
        f", controller window {campaign.get('window_ms')} ms, emulators' release {campaign.get('release_ms')} ms"
        if campaign.get("clock") == "sync" else ""))
    bad = 0
    for c in sorted(expected - set(cases)):
        print(f"FAIL {c}: not run")
        bad += 1
    for c in cases:
        try:
            why, info = judge(c, os.path.join(root, c), campaign)
        except (OSError, ValueError, KeyError) as e:
            why, info = [f"cannot read the case: {e}"], {}
        print(f"{'FAIL' if why else 'ok  '} {c}: {'; '.join(why) if why else 'detected, safe, recovered as expected'} {json.dumps(info)}")
        bad += bool(why)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
