#!/usr/bin/env python3
"""One Algorithm-1 iteration of the MIVIDA LPV design (K_c = 0, rate-bounded
channel, performance LMI, gain constraint (19)) solved twice on the same data:
by our Rust code (bench's example lpv_alg1_once, clarabel in Rust) and here
with cvxpy + Clarabel from PyPI, written independently from the equations in
controllers/src/lpv/lmis.rs's doc. Checks that η agrees within 1e-4 relative
and prints the time ratio.

usage: scripts/bench-lpv-design.py FRF.json [ORDER] [N_BASE]
"""
import json, os, subprocess, sys, tempfile, time
import numpy as np
import cvxpy as cp

def main():
    frf = sys.argv[1]
    order = int(sys.argv[2]) if len(sys.argv) > 2 else 4
    n_base = int(sys.argv[3]) if len(sys.argv) > 3 else 60
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    tmp = tempfile.mkdtemp(prefix="lpvbench-")
    out = os.path.join(tmp, "once.json")
    env = dict(os.environ)
    env.setdefault("CARGO_TARGET_DIR", os.path.join(root, "target"))
    t0 = time.time()
    subprocess.run(["cargo", "run", "-q", "--release", "-p", "bench", "--example", "lpv_alg1_once", "--",
                    frf, str(order), str(n_base), out], check=True, cwd=root, env=env, stdout=subprocess.DEVNULL)
    d = json.load(open(out))
    rust = d["rust"]
    n, m = d["order"], 3
    beta, c, tb, zeta, w, g = d["beta"], d["c_per_hz"], d["theta_bar"], d["zeta_hz"], d["w"], d["g_min"]
    ts = d["ts_s"]
    cx = lambda a: np.array(a)[..., 0] + 1j * np.array(a)[..., 1]
    X = [cp.Variable((m, m)) for _ in range(n + 1)]
    Y = [np.eye(m)] + [cp.Variable((m, m)) for _ in range(n)]
    t = cp.Variable()
    cons = []
    t1 = time.time()
    for f, p2, p1 in zip(d["freqs_hz"], d["p2"], d["p1"]):
        P2, P1 = cx(p2), cx(p1)
        om = 2 * np.pi * f * ts
        zi = np.exp(-1j * om)
        nb = 1.0 / (1 + beta * tb * zi + beta**2 * zi**2)
        Yz = sum(Y[i] * zi**i for i in range(n + 1))
        Xz = sum(X[i] * zi**i for i in range(n + 1))
        # stability: [[U, γB*], [γB, γ²(Φ + Φ* − I)]] with Φ_c = I, γ = 1/‖I‖_F
        phi = Yz + nb * (Xz @ P2)
        gam = 1 / np.sqrt(m)
        B = np.sqrt(2) * c * beta * nb * gam * cp.hstack([zi * Yz, Yz])
        U = cp.bmat([[t * np.eye(m), np.zeros((m, m))], [np.zeros((m, m)), zeta**-2 * np.eye(m)]])
        L = gam**2 * (phi + cp.conj(phi).T - np.eye(m))
        F = cp.bmat([[U, cp.conj(B).T], [B, L]])
        # performance: Φ_p = Y P2⁻¹ + N̄ X, Φ_pc = P2⁻¹, R = W Y P2⁻¹ P1
        P2i = np.linalg.inv(P2)
        php = Yz @ P2i + nb * Xz
        gp = 1 / np.linalg.norm(P2i)
        Lp = gp**2 * (php @ P2i.conj().T + P2i @ cp.conj(php).T - P2i @ P2i.conj().T)
        R = gp * w * (Yz @ (P2i @ P1))
        nd = P1.shape[1]
        Fp = cp.bmat([[np.eye(nd), cp.conj(R).T], [R, Lp]])
        for G in (F, Fp):
            Re, Im = cp.real(G), cp.imag(G)
            M = cp.bmat([[Re, -Im], [Im, Re]])
            cons.append(0.5 * (M + M.T) >> 0)
    X1 = sum(X)
    Y1 = sum(Y)
    cons.append(0.5 * (X1 + X1.T) - g * 0.5 * (Y1 + Y1.T) >> 0)
    prob = cp.Problem(cp.Minimize(t), cons)
    prob.solve(solver=cp.CLARABEL)
    t_py = time.time() - t1
    eta_py = prob.value ** -0.5
    rel = abs(eta_py - rust["eta_hz"]) / rust["eta_hz"]
    print(json.dumps({"order": n, "freqs": len(d["freqs_hz"]), "eta_rust_hz": rust["eta_hz"], "eta_cvxpy_hz": eta_py,
                      "rel_diff": rel, "rust_s": rust["total_s"], "cvxpy_s": t_py, "cvxpy_status": prob.status,
                      "time_ratio_cvxpy_over_rust": t_py / rust["total_s"]}, indent=1))
    if rel > 1e-4:
        print(f"FAIL: η differs by {rel:.2e} relative (> 1e-4)")
        sys.exit(1)
    print("ok: η agrees within 1e-4")

if __name__ == "__main__":
    main()
