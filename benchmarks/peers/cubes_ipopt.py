#!/usr/bin/env python3
"""IPOPT (through CasADi) on the cube-stacking instances of Postura's benchmark (paper Sec. VI-A).

The real-space formulation: each cube has a translation t in R^3 and a quaternion q in R^4 with
the equality |q|^2 = 1, each separating plane a distance d and a normal n in R^3 with |n|^2 = 1;
the vertex constraints use q/|q| and n/|n|. Exact Hessians (CasADi's automatic differentiation),
IPOPT's default options and linear solver. Every solver starts from the instance's initial point.

A solve counts as a success when IPOPT reports success and an independent recomputation of
every constraint at the returned point (NumPy, normalized q and n) finds no violation above the
file's feasibility tolerance. Prints one JSON line per instance file, in the format of
`postura bench cubes` (docs/formats.md), with "solver": "ipopt".

Usage: cubes_ipopt.py FILE [FILE ...] [--limit K]
"""
import argparse
import json
import statistics
import sys
import time

import casadi as ca
import numpy as np


def rotation(q):
    """Rotation matrix of a unit quaternion (w, x, y, z): works on CasADi and NumPy values."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


def vertices(size):
    h = 0.5 * size
    return [(sx * h, sy * h, sz * h) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]


def pairs(n):
    return [(i, j) for i in range(n) for j in range(i + 1, n)]


def vertex_heights(t, r, verts, normal):
    """(t + R v) . normal for the 8 vertices v."""
    out = []
    for v in verts:
        p = [t[a] + r[a][0] * v[0] + r[a][1] * v[1] + r[a][2] * v[2] for a in range(3)]
        out.append(p[0] * normal[0] + p[1] * normal[1] + p[2] * normal[2])
    return out


def build(data):
    """The NLP in CasADi: variables, cost, constraints and their bounds."""
    n = data["n_cubes"]
    verts = vertices(data["cube_size"])
    box = data["box_planes"]
    t = [ca.SX.sym(f"t{i}", 3) for i in range(n)]
    q = [ca.SX.sym(f"q{i}", 4) for i in range(n)]
    prs = pairs(n)
    d = [ca.SX.sym(f"d{i}_{j}", 1) for (i, j) in prs]
    nv = [ca.SX.sym(f"n{i}_{j}", 3) for (i, j) in prs]
    g, lbg, ubg = [], [], []
    rots = []
    for i in range(n):
        qn = q[i] / ca.norm_2(q[i])
        rots.append(rotation(qn))
        g.append(ca.dot(q[i], q[i]))
        lbg.append(1.0)
        ubg.append(1.0)
    for i in range(n):
        for plane in box:
            for h in vertex_heights(t[i], rots[i], verts, plane["n"]):
                g.append(h)
                lbg.append(plane["d"])
                ubg.append(np.inf)
    for p, (i, j) in enumerate(prs):
        g.append(ca.dot(nv[p], nv[p]))
        lbg.append(1.0)
        ubg.append(1.0)
        nn = nv[p] / ca.norm_2(nv[p])
        normal = [nn[0], nn[1], nn[2]]
        for h in vertex_heights(t[i], rots[i], verts, normal):
            g.append(h - d[p])
            lbg.append(0.0)
            ubg.append(np.inf)
        for h in vertex_heights(t[j], rots[j], verts, normal):
            g.append(h - d[p])
            lbg.append(-np.inf)
            ubg.append(0.0)
    x = ca.vertcat(*t, *q, *d, *nv)
    cost = sum(t[i][2] for i in range(n))
    return {"x": x, "f": cost, "g": ca.vertcat(*g)}, np.array(lbg), np.array(ubg)


def initial_point(inst):
    t = [c["t"] for c in inst["cubes"]]
    q = [c["q"] for c in inst["cubes"]]
    d = [[p["d"]] for p in inst["planes"]]
    nv = [p["n"] for p in inst["planes"]]
    return np.concatenate([np.ravel(a) for a in (t, q, d, nv) if len(a)])


def max_violation(data, xs):
    """Independent recomputation of every constraint at xs (NumPy)."""
    n = data["n_cubes"]
    verts = vertices(data["cube_size"])
    prs = pairs(n)
    t = xs[: 3 * n].reshape(n, 3)
    q = xs[3 * n : 7 * n].reshape(n, 4)
    d = xs[7 * n : 7 * n + len(prs)]
    nv = xs[7 * n + len(prs) :].reshape(len(prs), 3)
    worst = 0.0
    rots = []
    for i in range(n):
        norm = np.linalg.norm(q[i])
        worst = max(worst, abs(norm - 1.0))
        rots.append(np.array(rotation(q[i] / norm)))
    for i in range(n):
        for plane in data["box_planes"]:
            for h in vertex_heights(t[i], rots[i], verts, plane["n"]):
                worst = max(worst, plane["d"] - h)
    for p, (i, j) in enumerate(prs):
        norm = np.linalg.norm(nv[p])
        worst = max(worst, abs(norm - 1.0))
        nn = nv[p] / norm
        for h in vertex_heights(t[i], rots[i], verts, nn):
            worst = max(worst, d[p] - h)
        for h in vertex_heights(t[j], rots[j], verts, nn):
            worst = max(worst, h - d[p])
    return worst


def run_file(path, limit):
    with open(path) as f:
        data = json.load(f)
    nlp, lbg, ubg = build(data)
    solver = ca.nlpsol("cubes", "ipopt", nlp, {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}})
    tol = data["feasibility_tolerance"]
    instances = data["instances"][:limit] if limit else data["instances"]
    times, iters, costs, successes = [], [], [], 0
    for inst in instances:
        x0 = initial_point(inst)
        start = time.perf_counter()
        sol = solver(x0=x0, lbg=lbg, ubg=ubg)
        elapsed = time.perf_counter() - start
        stats = solver.stats()
        xs = np.array(sol["x"]).ravel()
        ok = stats["success"] and max_violation(data, xs) <= tol
        if ok:
            successes += 1
            times.append(elapsed)
            iters.append(stats["iter_count"])
            costs.append(float(sol["f"]))
    med = lambda v: statistics.median(v) if v else float("nan")
    per_iter = [t / max(i, 1) for t, i in zip(times, iters)]
    return {
        "solver": "ipopt",
        "formulation": "real",
        "hessian": "exact",
        "hessian_mode": "",
        "initial_hessian_scale": 1.0,
        "regularize_bfgs": False,
        "n_cubes": data["n_cubes"],
        "instances": len(instances),
        "success_rate": successes / len(instances),
        "median_iterations": med(iters),
        "median_time_s": med(times),
        "median_time_per_iteration_s": med(per_iter),
        "median_cost": med(costs),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--limit", type=int, default=None, help="first K instances of each file")
    args = ap.parse_args()
    for path in args.files:
        line = run_file(path, args.limit)
        print(json.dumps({k: (None if isinstance(v, float) and v != v else v) for k, v in line.items()}))
        sys.stdout.flush()


if __name__ == "__main__":
    main()
