#!/usr/bin/env python3
"""Table of a same-run cube-stacking comparison: Postura's JSON lines against a peer's.

Usage: compare_cubes.py POSTURA.jsonl PEER.jsonl
Prints, per number of cubes n, each solver's success, median iterations, median time and time
per iteration, the ratio of median times (peer / Postura), and the log-log slope of median time
against the number of tangent variables of the problem (6n + 3 n(n-1)/2) for each solver.
"""
import json
import math
import sys


def read(path):
    out = {}
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line:
                s = json.loads(line)
                out[s["n_cubes"]] = s
    return out


def tangent_variables(n):
    return 6 * n + 3 * n * (n - 1) // 2


def slope(rows):
    pts = [(math.log(tangent_variables(n)), math.log(s["median_time_s"])) for n, s in rows if s.get("median_time_s")]
    if len(pts) < 2:
        return float("nan")
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    num = sum((x - mx) * (y - my) for x, y in pts)
    den = sum((x - mx) ** 2 for x, _ in pts)
    return num / den


def ms(v):
    return "–" if v is None else f"{v * 1e3:.3g} ms"


def main():
    ours, peer = read(sys.argv[1]), read(sys.argv[2])
    name = next(iter(peer.values()))["solver"] if peer else "peer"
    print(f"| n | tangent variables | Postura success / iterations / time / per iteration | {name} success / iterations / time / per iteration | {name} time ÷ Postura time |")
    print("|---|---|---|---|---|")
    for n in sorted(set(ours) | set(peer)):
        a, b = ours.get(n), peer.get(n)
        cell = lambda s: "–" if s is None else f"{100 * s['success_rate']:.0f}% / {s['median_iterations']} / {ms(s['median_time_s'])} / {ms(s['median_time_per_iteration_s'])}"
        ratio = "–"
        if a and b and a.get("median_time_s") and b.get("median_time_s"):
            ratio = f"{b['median_time_s'] / a['median_time_s']:.1f}×"
        print(f"| {n} | {tangent_variables(n)} | {cell(a)} | {cell(b)} | {ratio} |")
    print()
    print(f"log-log slope of median time against tangent variables: Postura {slope(sorted(ours.items())):.2f}, {name} {slope(sorted(peer.items())):.2f}")


if __name__ == "__main__":
    main()
