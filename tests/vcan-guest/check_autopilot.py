"""Autopilot flight checks of a kernel-vcan run in lockstep (issue 5: "one
flight also over kernel vcan in the CI guest"), called by check_vcan_run.py's
autopilot_checks after its generic checks (record == candump and the E2E
counters of FIN_FB, FIN_CMD, MISSILE_IMU, MISSILE_AIR_DATA: gated always)
and its flight sanity (stable, Mach in the envelope, steps flown, law (26)
with the LMI's Q_i: gated always).

On the SYNC-clocked plant clock (scenarios/autopilot-steps.sh passes
`--plant-clock sync`) the airframe advances one period per SYNC and every
cycle waits for its sensors, so the guest's lateness does not reach the
flight, except for one thing: the fin rig applies a command on receipt, at
the last SYNC's plant time plus the bus time since it, capped at T - 1 ns
(docs/plant-clock.md). On the simulated bus the command lands ≈ 0.2-0.6 ms
into the period; in a guest behind real time it lands at the cap. So the
flight is the simulated bus's up to a fraction of a cycle of fin delay, not
bit for bit. Whenever lockstep held (no plant-clock release, no frame lost,
no alarm: check_mivida.lockstep_held), each flight figure is gated

- within the scenario's own bound (summary.json: settling < 1 s, overshoot
  < 10 %, steady-state error, stable, steps; the emulators' watchdog trips
  = 0 from their own counter), and
- against the same scenario on the simulated bus (the reference, same
  tables file) within TOLERANCES below.

On the wall clock, or when lockstep broke, they stay printed, not gated
(check_vcan_run.autopilot_checks' rows).
"""
from __future__ import annotations

from check_mivida import lockstep_held

# name: (relative, absolute floor) of |vcan - sim| <= max(rel * |sim|, abs).
# Measured (2026-12-14, autopilot-steps, host load 8): |diff| settling 0.001 s,
# overshoot 0.02 pct-pt, steady-state error 0.018 pct-pt; steps, stable equal.
# Why: the fin command acts up to ≈ 0.8 ms later in the guest than on the
# simulated bus (module doc); on this loop (crossover ≈ 10-20 rad/s) that is
# < 1° of phase. Settling is quantised by the 1 ms cycle and can jump where
# the response grazes the ±5 % band; overshoot and the steady-state error are
# percentages of the step.
TOLERANCES = {
    "settling_s_max": (0.05, 0.010),
    "overshoot_pct_max": (0.0, 0.5),
    "steady_state_err_max": (0.0, 0.2),
    "steps": (0.0, 0.0),
    "stable": (0.0, 0.0),
}


def _value(m):
    if isinstance(m, dict):
        return m.get("value")
    return m if isinstance(m, (int, float)) else None


def autopilot_lockstep_checks(rep, summaries: dict, ref) -> None:
    """Gate the flight figures of an autopilot run whenever lockstep held."""
    ctrl = summaries.get("ctrl") or {}
    emu = summaries.get("emu") or {}
    held, why = lockstep_held(ctrl, emu)
    if held is None:
        rep.add("autopilot: lockstep", None, f"{why}: flight figures printed, not gated")
        return
    rep.add("autopilot: lockstep (sync plant clock)", held, why)
    if not held:
        return
    wd = (emu.get("emulator") or {}).get("watchdog_trips")
    rep.add("autopilot: emu watchdog_trips (lockstep)", wd == 0, f"emulators {wd} (bound 0)")
    cm = ctrl.get("metrics", {})
    rm = (ref or {}).get("metrics", {})
    for name, (rel, absf) in TOLERANCES.items():
        m = cm.get(name)
        v, r = _value(m), _value(rm.get(name))
        if v is None:
            rep.add(f"autopilot: {name} (lockstep)", False, f"no value in ctrl/summary.json (sim {r})")
            continue
        lo, hi = (m.get("min"), m.get("max")) if isinstance(m, dict) else (None, None)
        in_bound = (lo is None or v >= lo) and (hi is None or v <= hi)
        lim = None if r is None else max(rel * abs(r), absf)
        near = r is not None and abs(v - r) <= lim + 1e-12
        rep.add(f"autopilot: {name} (lockstep)", in_bound and near,
                f"vcan {v:.6g}  sim {r if r is None else f'{r:.6g}'}"
                f"  bound [{'-' if lo is None else lo}, {'-' if hi is None else hi}]"
                + ("" if lim is None else f"  |diff| {abs(v - r):.3g} <= {lim:.3g}"))
