"""Independent check of `bench design autopilot`'s output (controller.json).

For every design point, from the scenario file's [emulator] table alone:
1. the linearised airframe with servo (own implementation of the equations in
   plant_emulators/src/missile/airframe.rs, written from the benchmark's
   formulas), compared with the Rust A, B, C;
2. the shaped plant, both Riccati solutions by scipy.linalg.solve_continuous_are,
   γ_min = sqrt(1 + ρ(XZ)), the observer-form gains K = -BᵀX and
   L = -[I - γ⁻²(I + ZX)]⁻¹ Z Cᵀ, compared with Rust to 1e-8 relative;
3. b(G_s, K) = 1/‖[I; K](I - G_s K)⁻¹[I, G_s]‖∞ by a dense frequency sweep
   refined with scipy.optimize (bounded Brent), to 1e-7 relative;
4. GM and PM of L = -K G_s by python-control's stability_margins, to 1e-6.

Usage: autopilot_design_check.py CONTROLLER_JSON SCENARIO_TOML
Prints one line per check; exits 1 on any failure."""
import json
import sys
import tomllib

import control as ct
import numpy as np
import scipy.linalg as sl
import scipy.optimize as so

D = 180.0 / np.pi
G0 = 9.80665


def linearise(em, alpha, M):
    af = em["airframe"]
    co = af["coefficients"]
    sc = {k: 1.0 for k in co}
    sc.update(af.get("scale", {}))
    c = {k: co[k] * sc[k] for k in co}
    S, d, m, I = af["area_m2"], af["diameter_m"], af["mass_kg"], af["iyy_kgm2"]
    p, a_s = af["pressure_pa"], af["sound_speed_mps"]
    w, z = em["servo"]["omega_rad_s"], em["servo"]["zeta"]
    xa = em["imu"]["x_a_m"]
    ad = alpha * D
    cm_alpha = c["a_m"] * ad**3 + c["b_m"] * ad * abs(ad) + c["c_m"] * (-7 + 8 * M / 3) * ad
    d0 = -cm_alpha / c["d_m"]  # degrees
    qb = 0.7 * p * M * M
    V = a_s * M
    kf = qb * S / m
    kq = qb * S * d / I
    CN = c["a_n"] * ad**3 + c["b_n"] * ad * abs(ad) + c["c_n"] * (2 - M / 3) * ad + c["d_n"] * d0
    dCN = (3 * c["a_n"] * ad**2 + 2 * c["b_n"] * abs(ad) + c["c_n"] * (2 - M / 3)) * D
    dCM = (3 * c["a_m"] * ad**2 + 2 * c["b_m"] * abs(ad) + c["c_m"] * (-7 + 8 * M / 3)) * D
    A = np.zeros((4, 4))
    A[0, 0] = kf / V * (dCN * np.cos(alpha) - CN * np.sin(alpha) - c["a_a"] * np.cos(alpha))
    A[0, 1] = 1.0
    A[0, 2] = kf / V * c["d_n"] * D * np.cos(alpha)
    A[1, 0] = kq * dCM
    A[1, 2] = kq * c["d_m"] * D
    A[2, 3] = 1.0
    A[3, 2] = -w * w
    A[3, 3] = -2 * z * w
    B = np.zeros((4, 1))
    B[3, 0] = w * w
    C = np.zeros((2, 4))
    C[0, 0] = (kf * dCN - xa * kq * dCM) / G0
    C[0, 2] = (kf * c["d_n"] * D - xa * kq * c["d_m"] * D) / G0
    C[1, 1] = 1.0
    return A, B, C


def shaped(A, B, C, k, zz, wq, ww):
    """States [x, xi, x_w]: W1 = k (s + z)/s before the servo (xi' = u_s),
    W2 = diag(1, wq s/(s + ww)) on [eta, q] (x_w' = ww (q - x_w))."""
    n = A.shape[0]
    As = np.zeros((n + 2, n + 2))
    As[:n, :n] = A
    As[:n, n:n + 1] = B * k * zz
    As[n + 1, :n] = ww * C[1]
    As[n + 1, n + 1] = -ww
    Bs = np.zeros((n + 2, 1))
    Bs[:n] = B * k
    Bs[n, 0] = 1.0
    Cs = np.zeros((2, n + 2))
    Cs[0, :n] = C[0]
    Cs[1, :n] = wq * C[1]
    Cs[1, n + 1] = -wq
    return As, Bs, Cs


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def hinf_sweep(A, B, C, Dm):
    def sig(w):
        G = C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + Dm
        return np.linalg.svd(G, compute_uv=False)[0]

    ws = np.logspace(-4, 5, 20000)
    s = np.array([sig(w) for w in ws])
    best = max(s.max(), sig(0.0))
    # Refine every grid local maximum within 1 % of the largest (the washout
    # and the integrator can give two nearly equal peaks).
    peaks = [i for i in range(len(ws))
             if s[i] >= s[max(i - 1, 0)] and s[i] >= s[min(i + 1, len(ws) - 1)] and s[i] > 0.99 * s.max()]
    for i in peaks:
        lo, hi = ws[max(i - 1, 0)], ws[min(i + 1, len(ws) - 1)]
        r = so.minimize_scalar(lambda w: -sig(w), bounds=(lo, hi), method="bounded",
                               options={"xatol": 1e-12 * hi})
        best = max(best, -r.fun)
    return best


def main():
    ctl = json.load(open(sys.argv[1]))
    em = tomllib.load(open(sys.argv[2], "rb"))["emulator"]
    gf = ctl["gamma_factor"]
    ok = True

    def check(name, err, tol):
        nonlocal ok
        good = err <= tol
        ok &= good
        print(f"{'ok  ' if good else 'FAIL'} {name}: {err:.3e} (tol {tol:g})")

    for pt in ctl["points"]:
        nm = pt["name"]
        A, B, C = linearise(em, ctl["alpha_rad"], pt["mach"])
        check(f"{nm} plant A", rel(pt["plant"]["a"], A), 1e-10)
        check(f"{nm} plant C", rel(pt["plant"]["c"], C), 1e-10)
        w = pt["weights"]
        As, Bs, Cs = shaped(A, B, C, w["k"], w["z_radps"], w["w_q"], w["q_washout_radps"])
        check(f"{nm} shaped A", rel(pt["shaped"]["a"], As), 1e-12)
        check(f"{nm} shaped C", rel(pt["shaped"]["c"], Cs), 1e-12)
        X = sl.solve_continuous_are(As, Bs, Cs.T @ Cs, np.eye(1))
        Z = sl.solve_continuous_are(As.T, Cs.T, Bs @ Bs.T, np.eye(2))
        check(f"{nm} X vs scipy", rel(pt["x"], X), 1e-8)
        check(f"{nm} Z vs scipy", rel(pt["z"], Z), 1e-8)
        gmin = np.sqrt(1 + max(abs(np.linalg.eigvals(X @ Z))))
        check(f"{nm} gamma_min", abs(pt["gamma_min"] - gmin) / gmin, 1e-8)
        g = gf * gmin
        n = As.shape[0]
        K = -Bs.T @ X
        L = -np.linalg.solve(np.eye(n) - (np.eye(n) + Z @ X) / g**2, Z @ Cs.T)
        check(f"{nm} K gain", rel(pt["k_gain"], K), 1e-8)
        check(f"{nm} L gain", rel(pt["l_gain"], L), 1e-8)
        # Four-block closed loop (positive feedback u = K(s) y).
        Ak, Bk, Ck = As + Bs @ K + L @ Cs, -L, K
        p, m, nk = 2, 1, n
        Acl = np.block([[As, Bs @ Ck], [Bk @ Cs, Ak]])
        Bcl = np.block([[np.zeros((n, p)), Bs], [Bk, np.zeros((nk, m))]])
        Ccl = np.block([[Cs, np.zeros((p, nk))], [np.zeros((m, n)), Ck]])
        Dcl = np.zeros((p + m, p + m))
        Dcl[:p, :p] = np.eye(p)
        assert max(np.linalg.eigvals(Acl).real) < 0
        b = 1.0 / hinf_sweep(Acl, Bcl, Ccl, Dcl)
        check(f"{nm} b(G,K) vs sweep", abs(pt["b_achieved"] - b) / b, 1e-7)
        Lsys = -ct.ss(Ak, Bk, Ck, np.zeros((1, 2))) * ct.ss(As, Bs, Cs, np.zeros((2, 1)))
        gm, pm, _, wgm, wpm, _ = ct.stability_margins(Lsys)
        gm_db = 20 * np.log10(gm)
        check(f"{nm} GM dB vs python-control", abs(pt["gm_db"] - gm_db) / abs(gm_db), 1e-6)
        check(f"{nm} PM deg vs python-control", abs(pt["pm_deg"] - pm) / abs(pm), 1e-6)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
