#!/usr/bin/env python3
"""Cross-check of the robot's periodic Riccati solution P2(t) (eq. (28)).

Usage: robot_riccati_check.py TABLE a0 a1 omega q2 r2

TABLE has one row per time: t followed by the 9 entries of P2(t) (row major)
as the Rust side interpolates them. Independently of the Rust code, this
script integrates (28) backwards with scipy's solve_ivp (DOP853, tight
tolerances) from P2 = I until one period no longer changes it, then compares
at every row (relative Frobenius error <= 1e-6) and checks periodicity:
integrating one period backwards from the Rust table's P2(T) must give back
its P2(0). Prints the worst errors; exits 1 on failure.
"""
import sys

import numpy as np
from scipy.integrate import solve_ivp


def rhs_factory(a0, a1, omega, q2, r2):
    def rhs(t, p):
        P = p.reshape(3, 3)
        u = a0 + a1 * np.sin(omega * t)
        A = np.array([[0.0, u, 0.0], [0.0, 0.0, u], [0.0, 0.0, 0.0]])
        B = np.array([[0.0], [0.0], [1.0]])
        C = np.array([[1.0, 0.0, 0.0]])
        dP = -(P @ A + A.T @ P - P @ B @ B.T @ P / r2 + q2 * C.T @ C)
        return dP.ravel()

    return rhs


def main():
    table = np.loadtxt(sys.argv[1])
    a0, a1, omega, q2, r2 = (float(v) for v in sys.argv[2:7])
    T = 2.0 * np.pi / omega
    rhs = rhs_factory(a0, a1, omega, q2, r2)
    opts = dict(method="DOP853", rtol=1e-12, atol=1e-12)
    P = np.eye(3).ravel()
    for k in range(50):
        sol = solve_ivp(rhs, (T, 0.0), P, **opts)
        Pn = sol.y[:, -1]
        change = np.linalg.norm(Pn - P) / np.linalg.norm(Pn)
        P = Pn
        if change < 1e-13:
            break
    else:
        print(f"scipy: not periodic after 50 periods (change {change:e})")
        return 1
    # Final period with dense output at the table's times.
    sol = solve_ivp(rhs, (T, 0.0), P, dense_output=True, **opts)
    worst = 0.0
    for row in table:
        t, Pr = row[0], row[1:]
        Ps = sol.sol(t % T)
        err = np.linalg.norm(Pr - Ps) / np.linalg.norm(Ps)
        worst = max(worst, err)
    # Periodicity of the Rust table, checked by scipy: from its P2(T) one
    # period backwards must give its P2(0).
    t0 = table[np.argmin(np.abs(table[:, 0])), 1:]
    iT = np.argmin(np.abs(table[:, 0] - T))
    back = solve_ivp(rhs, (T, 0.0), table[iT, 1:], **opts).y[:, -1]
    per = np.linalg.norm(back - t0) / np.linalg.norm(t0)
    sym = max(np.abs(r[1:].reshape(3, 3) - r[1:].reshape(3, 3).T).max() for r in table)
    eig = min(np.linalg.eigvalsh(r[1:].reshape(3, 3)).min() for r in table)
    print(f"rows {len(table)} worst_rel_err {worst:.3e} periodicity {per:.3e} asym {sym:.1e} min_eig {eig:.4e} scipy_periods {k + 1}")
    ok = worst <= 1e-6 and per <= 1e-6 and sym <= 1e-12 and eig > 0.0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
