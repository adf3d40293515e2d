"""Independent check of the LMI certificate of `bench design autopilot` (lmi.json).

1. From each loop's plant/gain matrices alone, numpy assembles the matrix of
   the autopilot paper's LMI (8) (written here from the paper, not from the
   Rust code) at the solver's P, Q_i, g_i, and computes its largest
   eigenvalue with numpy.linalg.eigvalsh: it must agree with the Rust value
   (1e-6 relative to the matrix's scale), and lmi_certificate_ok must equal
   "every largest eigenvalue < 0 and P, Q_i positive definite".
2. The Glover-McFarlane channel: B_w = [0, B_u], D_y = [I, 0], C_z = [C_y; 0],
   D_z = diag(I, 0), D_uz = [0; I] (the four-block loop), and K, L of each
   region equal controller.json's k_gain/l_gain.
3. cvxpy with its CLARABEL back end solves stage 1 (min sum g_i with
   F <= -eps I, P, Q_i >= eps I, common P) on the same loops: the optimal
   sum must agree with Rust's first stage within 2 % (interior-point
   tolerances on an ill-conditioned problem), and feasibility must agree.

Usage: autopilot_lmi_check.py LMI_JSON CONTROLLER_JSON
Prints one line per check; exits 1 on any failure."""
import json
import sys

import numpy as np


def lmi8(lp, P, Q, g):
    A, Bu, Bw, Cy = lp["a"], lp["b_u"], lp["b_w"], lp["c_y"]
    Dy, Cz, Dz, Duz = lp["d_y"], lp["c_z"], lp["d_z"], lp["d_uz"]
    K, L = lp["k"], lp["l"]
    nw, nz = Bw.shape[1], Cz.shape[0]
    Ak, Al = A + Bu @ K, A + L @ Cy
    r1 = [P @ Ak.T + Ak @ P, -Bu @ K, Bw, P @ (Cz + Duz @ K).T]
    r2 = [-(Bu @ K).T, Al.T @ Q + Q @ Al, Q @ (Bw + L @ Dy), -(Duz @ K).T]
    r3 = [Bw.T, (Bw + L @ Dy).T @ Q, -g * np.eye(nw), Dz.T]
    r4 = [(Cz + Duz @ K) @ P, -Duz @ K, Dz, -g * np.eye(nz)]
    return np.block([r1, r2, r3, r4])


def main():
    lmi = json.load(open(sys.argv[1]))
    ctl = json.load(open(sys.argv[2]))
    ok = True

    def check(name, cond, detail):
        nonlocal ok
        print(f"{'ok  ' if cond else 'FAIL'} {name}: {detail}")
        ok &= bool(cond)

    P = np.array(lmi["p"])
    Qs = [np.array(q) for q in lmi["q"]]
    g = lmi["g"]
    loops = []
    for e in lmi["loops"]:
        lp = {k: np.array(e[k]) for k in
              ["a", "b_u", "b_w", "c_y", "d_y", "c_z", "d_z", "d_uz", "k", "l"]}
        loops.append((e["region"], e["mach"], lp, e["max_eig"]))
    worst, max_dev = -np.inf, 0.0
    for i, m, lp, rust in loops:
        F = lmi8(lp, P, Qs[i], g[i])
        sym = np.abs(F - F.T).max()
        lam = np.linalg.eigvalsh(0.5 * (F + F.T)).max()
        scale = np.abs(F).max()
        max_dev = max(max_dev, abs(lam - rust) / scale)
        worst = max(worst, lam)
        if sym > 1e-9 * scale:
            check(f"symmetry at region {i} Mach {m:.3f}", False, sym)
    check("largest eigenvalues: numpy vs Rust", max_dev < 1e-6,
          f"max relative deviation {max_dev:.2e}")
    posdef = all(np.linalg.eigvalsh(M).min() > 0 for M in [P] + Qs)
    ours = bool(lmi["feasible"] and worst < 0 and posdef)
    check("lmi_certificate_ok recomputed", ours == lmi["lmi_certificate_ok"],
          f"numpy worst largest eigenvalue {worst:.3e}, P and Q_i positive definite {posdef}: "
          f"ok = {ours}, Rust {lmi['lmi_certificate_ok']}")
    # Channel structure and gains.
    dev = 0.0
    for i, m, lp, _ in loops:
        n, mu = lp["b_u"].shape
        p = lp["c_y"].shape[0]
        bw = np.hstack([np.zeros((n, p)), lp["b_u"]])
        dy = np.hstack([np.eye(p), np.zeros((p, mu))])
        cz = np.vstack([lp["c_y"], np.zeros((mu, n))])
        dz = np.zeros((p + mu, p + mu)); dz[:p, :p] = np.eye(p)
        duz = np.vstack([np.zeros((p, mu)), np.eye(mu)])
        for a, b in [(bw, lp["b_w"]), (dy, lp["d_y"]), (cz, lp["c_z"]), (dz, lp["d_z"]), (duz, lp["d_uz"])]:
            dev = max(dev, np.abs(a - b).max())
        pt = ctl["points"][i]
        for a, b in [(np.array(pt["k_gain"]), lp["k"]), (np.array(pt["l_gain"]), lp["l"])]:
            dev = max(dev, np.abs(a - b).max() / max(np.abs(a).max(), 1e-300))
    check("Glover-McFarlane channel and K_i, L_i", dev < 1e-12, f"max deviation {dev:.1e}")
    # Stage 1 by cvxpy + CLARABEL.
    import cvxpy as cp
    n = P.shape[0]
    q = len(Qs)
    eps = lmi["eps"]
    # The same diagonal balancing is not needed for correctness; scale states
    # by the loops' A magnitudes for the solver (Osborne), as any congruence.
    M = sum(np.abs(lp["a"]) for _, _, lp, _ in loops)
    t = np.ones(n)
    for _ in range(50):
        for k in range(n):
            r = sum((M[k, j] * t[k] / t[j]) ** 2 for j in range(n) if j != k)
            c = sum((M[j, k] * t[j] / t[k]) ** 2 for j in range(n) if j != k)
            if r > 0 and c > 0:
                t[k] *= (c / r) ** 0.25
    T, Ti = np.diag(t), np.diag(1 / t)
    Pv = cp.Variable((n, n), symmetric=True)
    Qv = [cp.Variable((n, n), symmetric=True) for _ in range(q)]
    gv = cp.Variable(q)
    cons = [Pv >> eps * np.eye(n)] + [Qi >> eps * np.eye(n) for Qi in Qv]
    for i, m, lp, _ in loops:
        s = dict(lp)
        s["a"] = T @ lp["a"] @ Ti
        s["b_u"], s["b_w"], s["l"] = T @ lp["b_u"], T @ lp["b_w"], T @ lp["l"]
        s["c_y"], s["c_z"], s["k"] = lp["c_y"] @ Ti, lp["c_z"] @ Ti, lp["k"] @ Ti
        F = lmi8_cvx(s, Pv, Qv[i], gv[i])
        size = F.shape[0]
        cons.append(-(F + F.T) / 2 - eps * np.eye(size) >> 0)
    prob = cp.Problem(cp.Minimize(cp.sum(gv)), cons)
    prob.solve(solver=cp.CLARABEL)
    feasible = prob.status in ("optimal", "optimal_inaccurate")
    check("stage-1 feasibility: cvxpy vs Rust", feasible == lmi["feasible"],
          f"cvxpy {prob.status}, Rust feasible {lmi['feasible']}")
    if feasible:
        ours, rust = float(prob.value), float(sum(lmi["g_first_stage"]))
        check("stage-1 optimum sum g_i: cvxpy vs Rust", abs(ours - rust) < 0.02 * rust,
              f"cvxpy {ours:.4f}, Rust {rust:.4f} (g_i cvxpy {np.round(gv.value, 3).tolist()}, "
              f"Rust {np.round(lmi['g_first_stage'], 3).tolist()})")
    sys.exit(0 if ok else 1)


def lmi8_cvx(lp, P, Q, g):
    import cvxpy as cp
    A, Bu, Bw, Cy = lp["a"], lp["b_u"], lp["b_w"], lp["c_y"]
    Dy, Cz, Dz, Duz = lp["d_y"], lp["c_z"], lp["d_z"], lp["d_uz"]
    K, L = lp["k"], lp["l"]
    nw, nz = Bw.shape[1], Cz.shape[0]
    Ak, Al = A + Bu @ K, A + L @ Cy
    r1 = [P @ Ak.T + Ak @ P, -Bu @ K, Bw, P @ (Cz + Duz @ K).T]
    r2 = [-(Bu @ K).T, Al.T @ Q + Q @ Al, Q @ (Bw + L @ Dy), -(Duz @ K).T]
    r3 = [Bw.T, (Bw + L @ Dy).T @ Q, -g * np.eye(nw), Dz.T]
    r4 = [(Cz + Duz @ K) @ P, -Duz @ K, Dz, -g * np.eye(nz)]
    return cp.bmat([r1, r2, r3, r4])


if __name__ == "__main__":
    main()
