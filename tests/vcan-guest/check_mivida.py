"""MIVIDA LPV checks of a kernel-vcan run (`mivida-fixed`, issue 4), called by
check_vcan_run.py after its generic checks (record == candump, E2E counters
of every E2E-protected message: MIVIDA_ACCEL, PMA1..6_STATUS, PMA_CMD_A/B,
SHAKER_CMD; those are gated always).

The experiment figures depend on the loop running at 1 kHz: the attenuation
is the rejection of a 60 Hz tone by a loop whose law, N(z, θ) and K(z), was
designed for one sample of delay at Ts = 1 ms. In a TCG guest whose
controller wakes many cycles late, the law runs on stale samples (it holds
its states and commands zero force on a stale cycle, see
docs/mivida-lpv-run.md): then the figures are printed beside the simulated
bus's, never gated. When the loop ran at rate (check_vcan_run.py's
comparability gate: at most 5 % of the cycles late):

- attenuation on x, y and z at least the scenario's own bound (20 dB at
  60 Hz: `attenuation_{x,y,z}_60hz_db`, min from summary.json);
- `stable` = 1 (bounded, no saturation runaway);
- the estimator's raw error rms within the scenario's bound;
- no watchdog trip in the emulators (their own counter).

On the SYNC-clocked plant clock (the default in the guest: scenarios/mivida-fixed.sh
passes `--plant-clock sync`) the loop's lateness does not reach the data: the
figures above are gated whenever lockstep held (no plant-clock release, no
frame lost, no alarm), however late the cycles were.

Always printed, never gated: the law's TET (`lpv_tet_p99_us`: CPU time of an
emulated CPU), and each figure beside the reference (`bench run mivida-fixed
--bus sim --sim-time`, same controller file, same --rho-hz).
"""
from __future__ import annotations

# Figures the generic checker compares against the reference at +-30 %; for
# this experiment they are judged here instead.
ATTENUATION = ("attenuation_x_60hz_db", "attenuation_y_60hz_db", "attenuation_z_60hz_db")
GATED_AT_RATE = ATTENUATION + ("stable", "rho_raw_error_rms_hz")
# Judged here from the emulators' summary (the controller side has no value).
OWN = GATED_AT_RATE + ("watchdog_trips",)
# Timing figures: CPU time under TCG describes the emulator.
TIMING = ("lpv_tet",)


def _value(m):
    if isinstance(m, dict):
        return m.get("value")
    return m if isinstance(m, (int, float)) else None


def _bound_ok(m) -> tuple[bool | None, str]:
    """The scenario's own bound on metric dict m: (ok, "[min, max]")."""
    if not isinstance(m, dict) or m.get("value") is None:
        return None, "no value"
    v, lo, hi = m["value"], m.get("min"), m.get("max")
    ok = (lo is None or v >= lo) and (hi is None or v <= hi)
    return ok, f"bound [{'-' if lo is None else lo}, {'-' if hi is None else hi}]"


def lockstep_held(ctrl: dict, emu: dict) -> tuple[bool | None, str]:
    """On the sync plant clock: (held, detail); (None, ...) on the wall clock.

    Held: the emulators never released the plant clock (SYNC silent for
    plant_sync_timeout_ms), no frame was lost and no sensor alarm was raised (a
    cycle whose answer did not come in within the window is stale).
    """
    if ctrl.get("plant_clock") != "sync":
        return None, "wall plant clock"
    rel = (emu.get("emulator") or {}).get("plant_clock_releases")
    lost = (ctrl.get("frames") or {}).get("lost")
    alarms = ctrl.get("alarms")
    held = rel == 0 and lost == 0 and alarms == 0
    return held, (f"plant-clock releases {rel}, frames lost {lost}, alarms {alarms}"
                  + ("" if held else ": the figures are printed, not gated"))


def mivida_checks(rep, summaries: dict, ref, comparable) -> None:
    """Re-judge the generic rows of a mivida_lpv run and add the experiment's checks.

    rep: check_vcan_run.Report; summaries: {"ctrl": ..., "emu": ...}; ref: the
    reference summary or None; comparable(summary) -> bool: the loop ran at rate.
    """
    ctrl = summaries.get("ctrl")
    if not ctrl or "mivida_lpv" not in ctrl:
        return
    at_rate = comparable(ctrl)
    late = f"{ctrl.get('missed_cycles')} of {ctrl.get('cycles')} cycles late"
    # On the SYNC-clocked plant clock (docs/plant-clock.md) the plant advances one
    # period per SYNC and each cycle waits for its answer: lateness does not reach
    # the loop, so the figures are gated whenever lockstep held.
    held, why = lockstep_held(ctrl, summaries.get("emu") or {})
    if held is not None:
        rep.add("mivida: lockstep (sync plant clock)", held, why)
        if held:
            at_rate = True
            late = f"{late}, lockstep held"
    cm = ctrl.get("metrics", {})
    rm = (ref or {}).get("metrics", {})
    rows = []
    for check, ok, detail in rep.rows:
        name = check[len("metric "):] if check.startswith("metric ") else None
        if name is not None and (name in OWN or name.startswith(TIMING)):
            continue  # judged below
        if check == "metrics vs reference":
            continue  # "no control metric to compare": this experiment's figures are judged below
        if check == "ctrl: exit code" and ok is not True:
            failed = [n for n, m in cm.items() if isinstance(m, dict) and not m.get("pass", True)]
            timing = [n for n in failed if n.startswith(TIMING) or n.startswith(("missed_cycles", "jitter", "latency"))]
            # The emulators' own figure, n/a on the controller side (its bound fails
            # there for want of a value): judged below from their summary.
            elsewhere = [n for n in failed if n == "watchdog_trips" and _value(cm.get(n)) is None]
            control = [n for n in failed if n not in timing and n not in elsewhere]
            if failed and (not control or not at_rate):
                ok, detail = True, (f"1, accepted: failed bounds {', '.join(failed)} are timing figures"
                                    + (f" or the emulators' own ({', '.join(elsewhere)}, judged below)" if elsewhere else "")
                                    + ("" if not control else f" or need the loop at rate ({late}, TCG)"))
            elif control:
                ok, detail = False, f"1: experiment bounds failed with the loop at rate: {', '.join(control)}"
        rows.append((check, ok, detail))
    rep.rows[:] = rows

    lpv = ctrl.get("mivida_lpv") or {}
    rlpv = (ref or {}).get("mivida_lpv") or {}
    gate_note = (("gated: lockstep held (sync plant clock)" if held else "gated: loop at rate") if at_rate
                 else f"loop not at rate ({late}, TCG): printed, not gated")
    for name in GATED_AT_RATE:
        m, r = cm.get(name), rm.get(name)
        ok, bound = _bound_ok(m)
        if name in ATTENUATION and _value(m) is None:
            # No closed-loop window (the loop never closed: a starved guest's
            # law holds on stale samples), or not a 60 Hz run.
            rep.add(f"mivida: {name}", False if at_rate else None,
                    f"no value in ctrl/summary.json (sim {_value(r)}; {gate_note})")
            continue
        # At rate a missing figure fails (ok None -> False).
        rep.add(f"mivida: {name}", bool(ok) if at_rate else None,
                f"vcan {_value(m)}  sim {_value(r)}  ({bound}; {gate_note})")
    # watchdog_trips is the emulators' figure (their counter; n/a on the controller side).
    emu = summaries.get("emu") or {}
    wd = (emu.get("emulator") or {}).get("watchdog_trips")
    if "watchdog_trips" in cm or "watchdog_trips" in rm:
        rep.add("mivida: emu watchdog_trips", (wd == 0) if at_rate else None,
                f"emulators {wd}  sim {_value(rm.get('watchdog_trips'))}  ({gate_note})")
    for name in sorted(set(cm) | set(rm)):
        if name.startswith(TIMING):
            rep.add(f"mivida: {name}", None,
                    f"vcan {_value(cm.get(name))}  sim {_value(rm.get(name))} (CPU time under TCG: not gated)")
    att, ratt = lpv.get("attenuation_db"), rlpv.get("attenuation_db")
    fmt = lambda a: "/".join("-" if x is None else f"{x:.2f}" for x in a) if isinstance(a, list) else str(a)
    rep.add("mivida: attenuation x/y/z dB", None,
            f"vcan {fmt(att)}  sim {fmt(ratt)}  paper (Table I, 60 Hz) 17.42/25.21/25.61")
    for k in ("rho_hat_error_hz", "peak_ratio", "clamped_fraction"):
        if k in lpv or k in rlpv:
            rep.add(f"mivida: {k}", None, f"vcan {lpv.get(k)}  sim {rlpv.get(k)} (not gated)")
    law = lpv.get("law") or {}
    interesting = {k: v for k, v in law.items() if any(s in k for s in ("stale", "reset", "saturation", "episode"))}
    if interesting:
        rep.add("mivida: law counters", None, ", ".join(f"{k} = {v}" for k, v in sorted(interesting.items())))
    if not lpv.get("stable", True):
        rep.add("mivida: stable_note", None, str(lpv.get("stable_note")))
