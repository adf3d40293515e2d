#!/usr/bin/env python3
"""The main job's report: one page over the whole MIVIDA experiment.

    scripts/mivida-report.py OUT      (OUT as written by scripts/main-job.sh)

Reads OUT/identify/summary.json, OUT/design/summary.json and every run's
summary.json (fixed-*/, sweep/, fast/), writes OUT/report.html (the tables
beside the paper's numbers, links to each step's own report and plots) and
OUT/summary.json (every step's pass and key figures). Exit 1 when a file is
missing or unreadable (named).
"""
import html
import json
import sys
from pathlib import Path

PAPER_INTERVALS = {"norate": [44, 76], "alg1": [54, 66], "alg2": [16, 104]}


def load(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        sys.exit(f"mivida-report: {path}: {e}")


def fmt(v, nd=2):
    if v is None:
        return "–"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt(x, nd) for x in v) + "]"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return f"{v:.{nd}f}"
    return html.escape(str(v))


def metric(summary, name):
    m = summary.get("metrics", {}).get(name)
    if isinstance(m, dict):
        return m.get("value")
    return m


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    out = Path(sys.argv[1])
    ident = load(out / "identify" / "summary.json")
    design = load(out / "design" / "summary.json")
    fixed = sorted(
        (p for p in out.glob("fixed-*") if (p / "summary.json").exists()),
        key=lambda p: float(p.name.split("-", 1)[1]),
    )
    runs = [(p.name, load(p / "summary.json")) for p in fixed]
    for name in ("sweep", "fast"):
        if (out / name / "summary.json").exists():
            runs.append((name, load(out / name / "summary.json")))

    rows = []
    agg = {"identify": {"pass": ident.get("pass"), "metrics": ident.get("metrics")}}
    dm = design.get("metrics", {})
    agg["design"] = {"pass": dm.get("certificate_ok"), "metrics": dm}
    for name, s in runs:
        lpv = s.get("mivida_lpv", {})
        att = lpv.get("attenuation_db")
        steps = lpv.get("steps", [])
        paper = steps[0].get("paper_db") if len(steps) == 1 else None
        rho = steps[0].get("rho_hz") if len(steps) == 1 else None
        rows.append((name, rho, att, paper, lpv.get("stable"), s.get("pass")))
        agg[name] = {
            "pass": s.get("pass"),
            "attenuation_db": att,
            "stable": lpv.get("stable"),
            "steps": [
                {"rho_hz": st.get("rho_hz"), "attenuation_db": st.get("attenuation_db")}
                for st in steps
            ],
        }
    agg["pass"] = all(v.get("pass") is True for k, v in agg.items() if isinstance(v, dict))
    (out / "summary.json").write_text(json.dumps(agg, indent=1))

    h = []
    h.append("<!doctype html><meta charset=utf-8><title>MIVIDA experiment</title>")
    h.append("<style>body{font-family:sans-serif;max-width:70em;margin:2em auto}"
             "td,th{padding:2px 8px;border-bottom:1px solid #ddd;text-align:right}"
             "td:first-child{text-align:left}.bad{color:#b00}</style>")
    h.append("<h1>MIVIDA: identification, LPV design and disturbance rejection</h1>")
    h.append("<p>Paper: <code>data-driven-lpv-mivida.md</code>, section IV. Bus: the simulated "
             "bus (the embedded default). Every step's own report is linked.</p>")
    h.append("<h2>1. Identification</h2><table>")
    for k in ("frf_max_rel_err_pct", "p1_max_rel_err_pct", "min_coherence", "experiment_s", "speedup"):
        h.append(f"<tr><td>{k}</td><td>{fmt(metric(ident, k), 4)}</td></tr>")
    h.append(f"</table><p>pass: {fmt(ident.get('pass'))} · <a href='identify/'>plots and FRF</a></p>")
    h.append("<h2>2. Design</h2><table><tr><th>interval</th><th>ours (Hz)</th><th>paper (Hz)</th></tr>")
    for key, label in (("norate", "no-rate (ref. [17])"), ("alg1", "Algorithm 1"), ("alg2", "Algorithm 2")):
        h.append(f"<tr><td>{label}</td><td>{fmt(dm.get('rho_interval_' + key + '_hz'))}</td>"
                 f"<td>{fmt(PAPER_INTERVALS[key], 0)}</td></tr>")
    h.append("</table><table>")
    for k in ("eta_alg1", "eta_alg2", "certificate_ok", "wall_s", "peak_rss_mb"):
        if k in dm:
            h.append(f"<tr><td>{k}</td><td>{fmt(dm.get(k), 3)}</td></tr>")
    h.append("</table><p><a href='design/design-report.html'>design report</a></p>")
    h.append("<h2>3. Disturbance rejection (Table I; Figs. 8, 9)</h2><table><tr><th>run</th><th>ρ (Hz)</th>"
             "<th>x / y / z (dB)</th><th>paper x / y / z (dB)</th><th>stable</th><th>bounds held</th></tr>")
    for name, rho, att, paper, stable, ok in rows:
        cls = "" if ok else " class=bad"
        h.append(f"<tr{cls}><td><a href='{name}/report.html'>{name}</a></td><td>{fmt(rho, 0)}</td>"
                 f"<td>{fmt(att, 1)}</td><td>{fmt(paper, 2)}</td><td>{fmt(stable)}</td><td>{fmt(ok)}</td></tr>")
    h.append("</table>")
    h.append(f"<p>All steps passed: <b>{fmt(agg['pass'])}</b>. Summary: <code>summary.json</code>.</p>")
    (out / "report.html").write_text("\n".join(h))
    print(f"mivida-report: {out / 'report.html'}, {out / 'summary.json'} (all passed: {agg['pass']})")


if __name__ == "__main__":
    main()
