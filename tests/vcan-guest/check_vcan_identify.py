#!/usr/bin/env python3
"""Check `bench identify mivida` over kernel vcan (the guest) against the same
identification on the simulated bus in virtual time (host side, after the guest).

    check_vcan_identify.py GUEST_OUT --ref REF_DIR

GUEST_OUT is the guest's out/ directory (identify/, identify.exit); REF_DIR is
`bench identify mivida --sim-time <same options> --out REF_DIR`.

What is compared, on P2 (3x3, 499 lines): at every entry where both estimates
have coherence >= 0.99, |P_vcan - P_sim| <= 1 % of |P_sim| + 4 sigma, sigma
the two estimates' noise std combined (the "noise bound"). Printed: how many
entries qualified, the worst ratio to the bound, and the worst relative
difference.

On the SYNC-clocked plant clock (`--plant-clock sync`, docs/plant-clock.md:
the plant advances one period per SYNC, the controller waits for its answer)
the guest's lateness does not reach the data, so the comparison is always
gated, provided lockstep held in every experiment: no frame lost, no stale
cycle, no release of the plant clock (each printed; any of them fails the
check, since on kernel vcan it is the bus path losing or delaying frames).
The guest's FRF is then the simulated bus's (same seed): the noise bound
applies, and the largest relative difference is printed (0 when bit-equal).

On the wall plant clock the comparison is gated only when the guest's loop
ran at rate: every experiment with at most MAX_MISSED_FRAC of its cycles
missed. Under TCG (software emulation, slow timers) a late cycle moves a
SYNC, and with it a sample and a command switch, so the FRF is then printed,
not gated - the same rule as check_vcan_run.py uses for control metrics.

A guest identification that fails outright (exit 2: no FRF written) fails
the check whenever it is gated, and is reported otherwise.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

MAX_MISSED_FRAC = 0.05
MIN_COHERENCE = 0.99
REL_TOL = 0.01
SIGMAS = 4.0


def load_frf(path: Path):
    d = json.loads(path.read_text())
    r = np.array(d["response"], dtype=float)
    return (
        np.array(d["frequencies_hz"], dtype=float),
        r[..., 0] + 1j * r[..., 1],
        np.array(d["coherence"], dtype=float),
        np.array(d["noise_std"], dtype=float),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="the guest's out/ directory")
    ap.add_argument("--ref", type=Path, required=True, help="the sim-bus identification directory")
    a = ap.parse_args(argv)
    gdir = a.out / "identify"
    rc_path = a.out / "identify.exit"
    rc = rc_path.read_text().strip() if rc_path.exists() else "?"
    print(f"identify over kernel vcan: exit {rc}")

    at_rate = None
    lockstep = None  # sync plant clock: did lockstep hold in every experiment?
    summ = gdir / "summary.json"
    if summ.exists():
        s = json.loads(summ.read_text())
        fracs = []
        held = []
        for e in s.get("experiments", []):
            n = max(1.0, float(e.get("duration_s") or 0) * 1000.0)
            fracs.append(float(e.get("missed_cycles") or 0) / n)
            breaks = {k: int(e.get(k) or 0) for k in ("frames_lost", "stale_cycles", "plant_clock_releases")}
            held.append(not any(breaks.values()))
            print(f"  experiment {e.get('frf')} {e.get('excited')}: {e.get('missed_cycles')} missed cycles "
                  f"({100 * fracs[-1]:.1f} %), {breaks['frames_lost']} frames lost, {breaks['stale_cycles']} stale "
                  f"cycles, {breaks['plant_clock_releases']} plant-clock releases, wall {e.get('wall_s', 0):.1f} s")
        at_rate = bool(fracs) and max(fracs) <= MAX_MISSED_FRAC
        if s.get("plant_clock") == "sync":
            lockstep = bool(held) and all(held)
        for name, m in sorted(s.get("metrics", {}).items()):
            print(f"  metric {name} = {m.get('value')} ({'ok' if m.get('pass') else 'FAIL'}: {m.get('note', '')})")
    else:
        # Refused before the summary (coherence check): read the experiments' own summaries.
        fracs = []
        held = []
        for d in sorted((gdir / "experiments").glob("*")):
            p = d / "summary.json"
            if p.exists():
                e = json.loads(p.read_text())
                n = max(1, int(e.get("cycles") or 0))
                fracs.append(int(e.get("missed_cycles") or 0) / n)
                lost = int((e.get("frames") or {}).get("lost") or 0)
                rel = int((e.get("emulator") or {}).get("plant_clock_releases") or 0)
                held.append(lost == 0 and rel == 0)
                print(f"  experiment {d.name}: {e.get('missed_cycles')} missed of {n} cycles, "
                      f"{lost} frames lost, {rel} plant-clock releases")
                if e.get("plant_clock") == "sync":
                    lockstep = bool(held) and all(held)
        at_rate = bool(fracs) and max(fracs) <= MAX_MISSED_FRAC
    if lockstep is not None:
        gate = "gated (sync plant clock: lateness does not reach the data)"
        print(f"  sync plant clock: lockstep {'held' if lockstep else 'BROKEN'} in every experiment")
        if not lockstep:
            print("identify check: FAIL: on the sync plant clock a lost frame, a stale cycle or a clock "
                  "release over kernel vcan is the bus path's fault")
            return 1
        print(f"  the guest's loop {'ran at rate' if at_rate else 'did not run at rate'}: FRF comparison {gate}")
        at_rate = True  # gate everything below
    else:
        gate = "gated" if at_rate else f"printed, not gated (> {100 * MAX_MISSED_FRAC:.0f} % late cycles: TCG timing)"
        print(f"  the guest's loop {'ran at rate' if at_rate else 'did not run at rate'}: FRF comparison {gate}")

    gfrf = gdir / "frf.json"
    if not gfrf.exists():
        out_txt = a.out / "identify.stdout"
        if out_txt.exists():
            print("  " + "\n  ".join(out_txt.read_text().strip().splitlines()[-6:]))
        print(f"identify check: no FRF from the guest -> {'FAIL' if at_rate else 'not gated'}")
        return 1 if at_rate else 0
    f, pg, cg, sg = load_frf(gfrf)
    fr, pr, cr, sr = load_frf(a.ref / "frf.json")
    if f.shape != fr.shape or pg.shape != pr.shape or not np.allclose(f, fr):
        print(f"identify check: FAIL: grids differ ({pg.shape} vs {pr.shape})")
        return 1
    m = (cg >= MIN_COHERENCE) & (cr >= MIN_COHERENCE)
    if not m.any():
        print(f"identify check: no entry coherent in both -> {'FAIL' if at_rate else 'not gated'}")
        return 1 if at_rate else 0
    diff = np.abs(pg - pr)
    bound = REL_TOL * np.abs(pr) + SIGMAS * np.sqrt(sg ** 2 + sr ** 2)
    ratio = np.where(m, diff / bound, 0.0)
    rel = np.where(m, diff / np.abs(pr), 0.0)
    k = np.unravel_index(np.argmax(ratio), ratio.shape)
    ok = bool(ratio.max() <= 1.0)
    print(f"  {int(m.sum())} of {m.size} entries coherent in both; worst |P_vcan - P_sim| / bound = "
          f"{ratio.max():.2f} at {f[k[0]]:.0f} Hz ({k[1]},{k[2]}); worst relative difference "
          f"{rel.max():.3g} (0: bit for bit)")
    verdict = "ok" if ok else ("FAIL" if at_rate else "outside the bound, not gated")
    print(f"identify check: {verdict}")
    return 0 if ok or not at_rate else 1


if __name__ == "__main__":
    sys.exit(main())
