"""Check Riccati solutions and H∞ norms computed in Rust against scipy.

Reads JSON from stdin: {"care": [{"a","b","q","x"}...], "hinf": [{"a","b","c","d","norm"}...]}
(matrices as row lists). For each CARE: X_scipy = solve_continuous_are(A, B, Q, I);
prints the largest relative difference ‖X − X_scipy‖_F/‖X_scipy‖_F. For each H∞ norm:
a dense sweep refined with bounded Brent; prints the largest relative difference.
Output: one JSON line {"care_max_rel": …, "hinf_max_rel": …}."""
import json
import sys

import numpy as np
import scipy.linalg as sl
import scipy.optimize as so


def hinf(A, B, C, D):
    def sig(w):
        G = C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D
        return np.linalg.svd(G, compute_uv=False)[0]

    ws = np.logspace(-3, 4, 6000)
    s = np.array([sig(w) for w in ws])
    best = max(s.max(), sig(0.0))
    for i in np.argsort(s)[-3:]:
        lo, hi = ws[max(i - 1, 0)], ws[min(i + 1, len(ws) - 1)]
        r = so.minimize_scalar(lambda w: -sig(w), bounds=(lo, hi), method="bounded",
                               options={"xatol": 1e-13 * hi})
        best = max(best, -r.fun)
    return best


d = json.load(sys.stdin)
care = 0.0
for p in d["care"]:
    A, B, Q, X = (np.array(p[k], float) for k in ("a", "b", "q", "x"))
    Xs = sl.solve_continuous_are(A, B, Q, np.eye(B.shape[1]))
    e = np.linalg.norm(X - Xs) / np.linalg.norm(Xs)
    if e > 1e-8:
        G = B @ B.T
        res = lambda Y: np.linalg.norm(A.T @ Y + Y @ A - Y @ G @ Y + Q) / np.linalg.norm(Q)
        H = np.block([[A, -G], [-Q, -A.T]])
        gap = min(abs(np.linalg.eigvals(H).real))
        print(f"n={A.shape[0]}: rel diff {e:.2e}, residual rust {res(X):.2e} scipy {res(Xs):.2e}, "
              f"min |Re λ(H)| {gap:.2e}, cond(X) {np.linalg.cond(Xs):.2e}", file=sys.stderr)
    care = max(care, e)
hn = 0.0
for p in d["hinf"]:
    A, B, C, D = (np.array(p[k], float) for k in ("a", "b", "c", "d"))
    h = hinf(A, B, C, D)
    if abs(p["norm"] - h) / h > 1e-9:
        print(f"hinf n={A.shape[0]}: rust {p['norm']!r} sweep {h!r}", file=sys.stderr)
    hn = max(hn, abs(p["norm"] - h) / h)
print(json.dumps({"care_max_rel": care, "hinf_max_rel": hn}))
