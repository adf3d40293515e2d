#!/usr/bin/env python3
"""Cross-check of the MIVIDA LPV law's recursions (controllers::lpv::law)
against scipy.signal.lfilter and an independent direct evaluation.

Usage: lpv_law_check.py CASES.json

CASES.json holds a list of cases, each with the coefficients (x, y: lists of
n+1 matrices), beta, n_position, the input a[k][c], theta[k], and the Rust
output force[k][r]. For every case:

- "direct": the two recursions of docs/mivida-controller-format.md written
  out in numpy (matrix form), time-varying theta;
- "lfilter" (only when theta is constant and Y = y(z) I): per channel pair,
  scipy.signal.lfilter of N = 1/(1 + beta theta z^-1 + beta^2 z^-2) and of
  X_rc(z)/y(z), summed.

Exit 0 when every case agrees within 1e-9 relative to the output's scale.
"""
import json
import sys

import numpy as np
from scipy.signal import lfilter


def direct(c):
    x = np.array(c["x"])  # (n+1, nu, ne)
    y = np.array(c["y"])  # (n+1, nu, nu)
    a = np.array(c["a"])  # (K, ne)
    th = np.array(c["theta"])
    b = c["beta"]
    n = x.shape[0] - 1
    nu, ne = x.shape[1], x.shape[2]
    K = a.shape[0]
    out = np.zeros((K, nu))
    e = np.zeros((K, ne))
    u = np.zeros((K, nu))
    if c["n_position"] == "input":
        v = np.zeros((K, ne))
        for k in range(K):
            v1 = v[k - 1] if k >= 1 else 0.0
            v2 = v[k - 2] if k >= 2 else 0.0
            v[k] = a[k] - b * th[k] * v1 - b * b * v2
            e[k] = v[k]
            acc = sum(x[i] @ e[k - i] for i in range(n + 1) if k - i >= 0)
            acc = acc - sum(y[i] @ u[k - i] for i in range(1, n + 1) if k - i >= 0)
            u[k] = acc
            out[k] = -u[k]
    else:
        v = np.zeros((K, nu))
        for k in range(K):
            e[k] = a[k]
            acc = sum(x[i] @ e[k - i] for i in range(n + 1) if k - i >= 0)
            acc = acc - sum(y[i] @ u[k - i] for i in range(1, n + 1) if k - i >= 0)
            u[k] = acc
            v1 = v[k - 1] if k >= 1 else 0.0
            v2 = v[k - 2] if k >= 2 else 0.0
            v[k] = u[k] - b * th[k] * v1 - b * b * v2
            out[k] = -v[k]
    return out


def with_lfilter(c):
    x = np.array(c["x"])
    y = np.array(c["y"])
    a = np.array(c["a"])
    th = c["theta"][0]
    b = c["beta"]
    nu, ne = x.shape[1], x.shape[2]
    den_y = y[:, 0, 0]
    den_n = [1.0, b * th, b * b]
    out = np.zeros((a.shape[0], nu))
    for r in range(nu):
        for col in range(ne):
            # N and K commute for a scalar N: one chain serves both positions.
            s = lfilter([1.0], den_n, a[:, col])
            out[:, r] -= lfilter(x[:, r, col], den_y, s)
    return out


def main():
    cases = json.load(open(sys.argv[1]))
    ok = True
    for c in cases:
        got = np.array(c["force"])
        scale = max(1e-300, np.max(np.abs(got)))
        want = direct(c)
        err = np.max(np.abs(got - want)) / scale
        line = f"{c['name']}: direct max rel err {err:.2e}"
        good = err <= 1e-9
        th = np.array(c["theta"])
        y = np.array(c["y"])
        diag_y = all(
            np.allclose(y[i], y[i, 0, 0] * np.eye(y.shape[1]), atol=0, rtol=0)
            for i in range(y.shape[0])
        )
        if np.all(th == th[0]) and diag_y:
            want2 = with_lfilter(c)
            err2 = np.max(np.abs(got - want2)) / scale
            line += f", lfilter max rel err {err2:.2e}"
            good &= err2 <= 1e-9
        print(("ok   " if good else "FAIL ") + line + f" (output scale {scale:.3e})")
        ok &= good
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
