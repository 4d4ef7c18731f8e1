#!/usr/bin/env python3
"""postura-qp against DAQP on the Maros-Meszaros problems of the shared data, same run.

For each problem file of DIR (one instance each, the format of `postura bench qp`), the
Postura side is `postura bench qp --instances FILE` (its JSON line: status, median time of
the whole solve call, objective); the DAQP side is `daqp.solve` on the same data (median of
DAQP's own setup + solve times). Both points are checked here alike: the objective error
against the published optimum of manifest.json (constant r included), relative to
max(1, |published|), and the largest constraint violation divided by the row norm.

Prints a Markdown table and writes the raw figures as JSON (--json).
Usage: qp_daqp.py --postura target/release/postura --dir ../shared/bench/qp/maros_meszaros
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import daqp
import numpy as np

INF = 1e30  # DAQP's infinity


def load(path):
    d = json.loads(Path(path).read_text())
    inst = d["instances"][0]

    def vec(v, inf):
        return np.array([inf if x is None else float(x) for x in v])

    n = len(inst["g"])
    m = len(inst["l"])
    return {
        "H": np.array(inst["H"], dtype=float).reshape(n, n),
        "g": np.array(inst["g"], dtype=float),
        "A": np.array(inst["A"], dtype=float).reshape(m, n),
        "l": vec(inst["l"], -np.inf),
        "u": vec(inst["u"], np.inf),
        "zl": vec(inst["zl"], -np.inf),
        "zu": vec(inst["zu"], np.inf),
    }


def objective(p, z):
    return 0.5 * z @ p["H"] @ z + p["g"] @ z


def violation(p, z):
    """Largest violation, rows divided by their Euclidean norm, bounds unscaled."""
    az = p["A"] @ z
    norms = np.linalg.norm(p["A"], axis=1)
    norms[norms == 0] = 1.0
    rows = np.maximum(p["l"] - az, az - p["u"]) / norms
    bounds = np.maximum(p["zl"] - z, z - p["zu"])
    return float(max(0.0, rows.max(initial=0.0), bounds.max(initial=0.0)))


def run_daqp(p, repeats):
    n = len(p["g"])
    clip = lambda v: np.clip(v, -INF, INF)
    bu = np.concatenate([clip(p["zu"]), clip(p["u"])])
    bl = np.concatenate([clip(p["zl"]), clip(p["l"])])
    sense = np.where(bl == bu, 5, 0).astype(np.int32)
    times = []
    out = None
    for _ in range(repeats):
        x, fval, flag, info = daqp.solve(
            p["H"], p["g"], p["A"], bu, bl, sense, eps_prox=-1.0
        )
        times.append(info["setup_time"] + info["solve_time"])
        out = (np.asarray(x, dtype=float).reshape(n), flag)
    return out[0], out[1], statistics.median(times)


def run_postura(binary, path, repeats):
    with tempfile.TemporaryDirectory() as tmp:
        sols = Path(tmp) / "solutions.json"
        res = subprocess.run(
            [binary, "bench", "qp", "--instances", str(path), "--repeats", str(repeats),
             "--clarabel-repeats", "0", "--solutions", str(sols)],
            capture_output=True, text=True, check=True,
        )
        out = json.loads(res.stdout.strip().splitlines()[-1])["per_instance"][0]
        z = json.loads(sols.read_text())["instances"][0]["z"]
    if z:
        out["z"] = z
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--postura", required=True, help="the postura binary (release)")
    ap.add_argument("--dir", required=True, help="the maros_meszaros directory")
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--json", help="write the raw figures here")
    a = ap.parse_args()
    d = Path(a.dir)
    manifest = json.loads((d / "manifest.json").read_text())["problems"]
    rows = []
    for name in sorted(manifest):
        info = manifest[name]
        p = load(d / f"{name}.json")
        f_star, r = info["published"], info["r"]
        scale = max(1.0, abs(f_star))
        po = run_postura(a.postura, d / f"{name}.json", a.repeats)
        row = {"name": name, "n": info["n"], "m": info["m"], "group": info["group"],
               "postura_status": po["status"], "postura_time_s": po.get("time_s"),
               "postura_error": po.get("error")}
        if po.get("objective") is not None:
            # The reported point's objective, recomputed from the data like DAQP's.
            row["postura_objective_error"] = abs(po["objective"] + r - f_star) / scale
        if "z" in po:
            row["postura_violation"] = violation(p, np.array(po["z"]))
        else:
            row["postura_violation"] = po.get("primal_residual")
        x, flag, t = run_daqp(p, a.repeats)
        row.update({"daqp_exitflag": int(flag), "daqp_time_s": t,
                    "daqp_objective_error": abs(objective(p, x) + r - f_star) / scale,
                    "daqp_violation": violation(p, x)})
        rows.append(row)
        print(name, row, file=sys.stderr)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))

    def e(v):
        return "–" if v is None else f"{v:.1e}"

    def ms(v):
        return "–" if v is None else f"{1e3 * v:.3f}"

    print("| problem | n | m | postura-qp status | objective error | violation | time (ms) "
          "| DAQP exit flag | objective error | violation | time (ms) | DAQP / postura |")
    print("|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for w in rows:
        pt, dt = w["postura_time_s"], w["daqp_time_s"]
        ratio = f"{dt / pt:.2f}" if pt else "–"
        print(f"| {w['name']} | {w['n']} | {w['m']} | {w['postura_status']} "
              f"| {e(w.get('postura_objective_error'))} | {e(w.get('postura_violation'))} "
              f"| {ms(pt)} | {w['daqp_exitflag']} | {e(w['daqp_objective_error'])} "
              f"| {e(w['daqp_violation'])} | {ms(dt)} | {ratio} |")


if __name__ == "__main__":
    main()
