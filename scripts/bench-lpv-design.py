#!/usr/bin/env python3
"""One Algorithm-1 iteration of the MIVIDA LPV design (K_c = 0, rate-bounded
channel, performance LMI, gain constraint (19)) solved twice on the same data:
by our Rust code (bench's example lpv_alg1_once, clarabel in Rust) and here
with cvxpy + Clarabel from PyPI, written independently from the equations in
controllers/src/lpv/lmis.rs's doc. Checks that η agrees within 1e-4 relative
and prints the time ratio.

usage: scripts/bench-lpv-design.py FRF.json [ORDER] [N_BASE]
Environment: LPV_TOL (both solvers' tol_feas / tol_gap_abs / tol_gap_rel,
default 1e-8), LPV_ETA_REF_HZ (τ = η_ref² t on both sides, default 0: unscaled),
LPV_ONCE_BIN (a built lpv_alg1_once instead of cargo run), LPV_ONCE_ARGS
("lifted faer", …), LPV_TRUST_R (trust region |coefficient| ≤ R on both sides,
SolveOptions::trust_radius; default 0: none), LPV_KTRATIO (both solvers'
tol_ktratio, default 1e-6), LPV_MAX_ITER (default 200), LPV_VAR_SCALE (both sides
solve for coefficients / var_scale, SolveOptions::var_scale; default 0: unscaled),
LPV_TOL_FEAS (tol_feas alone on both sides, default LPV_TOL).
Passes only when η agrees within 1e-4 relative *and* both solvers call their
point optimal (Rust "Solved", cvxpy "optimal"; not AlmostSolved / optimal_inaccurate).
Both solutions are checked against their own constraints (smallest eigenvalue
of every LMI at the returned point), so a disagreement in η can be told apart
from a solution that is infeasible by more than the tolerance.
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
    once = os.environ.get("LPV_ONCE_BIN")  # a built lpv_alg1_once (skips cargo)
    cmd = [once] if once else ["cargo", "run", "-q", "--release", "-p", "bench", "--example", "lpv_alg1_once", "--"]
    subprocess.run(cmd + [frf, str(order), str(n_base), out] + os.environ.get("LPV_ONCE_ARGS", "").split(),
                   check=True, cwd=root, env=env, stdout=subprocess.DEVNULL)
    d = json.load(open(out))
    rust = d["rust"]
    n, m = d["order"], 3
    beta, c, tb, zeta, w, g = d["beta"], d["c_per_hz"], d["theta_bar"], d["zeta_hz"], d["w"], d["g_min"]
    ts = d["ts_s"]
    cx = lambda a: np.array(a)[..., 0] + 1j * np.array(a)[..., 1]
    # Coefficients solved for in units of LPV_VAR_SCALE (the Rust side's
    # SolveOptions::var_scale; default 1: unscaled).
    vs = float(os.environ.get("LPV_VAR_SCALE", "0")) or 1.0
    X = [vs * cp.Variable((m, m)) for _ in range(n + 1)]
    Y = [np.eye(m)] + [vs * cp.Variable((m, m)) for _ in range(n)]
    t = cp.Variable()  # τ = s² t (s = sref; 1: t itself)
    sref = float(os.environ.get("LPV_ETA_REF_HZ", "0")) or 1.0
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
        # τ = s² t, the δθ columns of B scaled by s (the Rust side's eta_ref_hz)
        B = np.sqrt(2) * c * beta * nb * gam * cp.hstack([sref * zi * Yz, Yz])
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
    # Trust region |coefficient| ≤ R round K_c = 0 (the Rust side's trust_radius).
    trust_r = float(os.environ.get("LPV_TRUST_R", "0"))
    box = [cp.abs(v) <= trust_r for v in X + Y[1:]] if trust_r > 0 else []
    prob = cp.Problem(cp.Minimize(t), cons + box)
    tol = float(os.environ.get("LPV_TOL", "1e-8"))
    opts = dict(tol_feas=float(os.environ.get("LPV_TOL_FEAS", tol)), tol_gap_abs=tol, tol_gap_rel=tol,
                tol_ktratio=float(os.environ.get("LPV_KTRATIO", "1e-6")),
                max_iter=int(os.environ.get("LPV_MAX_ITER", "200")))
    prob.solve(solver=cp.CLARABEL, **opts)
    t_py = time.time() - t1
    eta_py = (prob.value / sref**2) ** -0.5
    rel = abs(eta_py - rust["eta_hz"]) / rust["eta_hz"]
    min_eig = min(float(np.linalg.eigvalsh(0.5 * (c.expr.value + c.expr.value.T)).min()) for c in cons)
    coeff_max = max(float(np.abs(v.value).max()) for v in X + Y[1:])
    ex = getattr(prob.solver_stats, "extra_stats", None)
    py_res = {k: float(getattr(ex, k)) for k in ("r_prim", "r_dual", "obj_val", "obj_val_dual", "iterations") if hasattr(ex, k)}
    print(json.dumps({"order": n, "freqs": len(d["freqs_hz"]), "eta_rust_hz": rust["eta_hz"], "eta_cvxpy_hz": eta_py,
                      "rel_diff": rel, "rust_s": rust["total_s"], "cvxpy_s": t_py, "cvxpy_status": prob.status,
                      "cvxpy_compile_s": getattr(prob, "compilation_time", None),
                      "cvxpy_solver_s": prob.solver_stats.solve_time,
                      "cvxpy_min_lmi_eig": min_eig, "cvxpy_coeff_max_abs": coeff_max, "cvxpy_residuals": py_res,
                      "tol": tol, "eta_ref_hz": sref, "trust_radius": trust_r, "var_scale": vs, "solver_opts": opts,
                      "rust_min_cone_eig": rust.get("min_cone_eig"), "rust_res_primal": rust.get("res_primal"),
                      "rust_res_dual": rust.get("res_dual"), "rust_gap_rel": rust.get("gap_rel"),
                      "rust_iterations": rust.get("iterations"), "rust_status": rust.get("status"),
                      "rust_coeff_max_abs": rust.get("coeff_max_abs"),
                      "time_ratio_cvxpy_over_rust": t_py / rust["total_s"]}, indent=1))
    ok = True
    if rel > 1e-4:
        print(f"FAIL: η differs by {rel:.2e} relative (> 1e-4)")
        ok = False
    # Both sides must call their point optimal, not "almost" / "inaccurate".
    if rust.get("status") != "Solved" or prob.status != "optimal":
        print(f"FAIL: status Rust {rust.get('status')}, cvxpy {prob.status} (need Solved / optimal)")
        ok = False
    if not ok:
        sys.exit(1)
    print("ok: η agrees within 1e-4, both Solved / optimal")

if __name__ == "__main__":
    main()
