#!/usr/bin/env python3
"""Markdown tables from `postura bench postures --json` lines (read on stdin).

Each cell is the success rate (converged and verified) and the median time of the
successful solves; cells where some converged solves fail the verifier say how many.
Then the failure reasons (Table I) per Hessian option, over every contact count and
fraction.
"""
import json
import sys


def main():
    rows = [json.loads(line) for line in sys.stdin if line.startswith("{")]
    fractions = sorted({r["fraction"] for r in rows}, reverse=True)
    keys = []
    for r in rows:
        k = (r["contacts"], r["hessian"])
        if k not in keys:
            keys.append(k)
    print("| contacts | Hessian | " + " | ".join(f"n = {f}" for f in fractions) + " |")
    print("|---|---|" + "---|" * len(fractions))
    for c, h in keys:
        cells = []
        for f in fractions:
            x = next((r for r in rows if (r["contacts"], r["hessian"], r["fraction"]) == (c, h, f)), None)
            if x is None:
                cells.append("")
                continue
            t = x.get("median_time_s")
            cell = f"{100 * x['success_rate']:.0f}% / " + (f"{1e3 * t:.0f} ms" if t else "-")
            unverified = x.get("converged", x["successes"]) - x["successes"]
            if unverified:
                cell += f" ({unverified} unverified)"
            cells.append(cell)
        print(f"| {c} | {h} | " + " | ".join(cells) + " |")
    failures = {}
    for r in rows:
        e = failures.setdefault(r["hessian"], {})
        for k, v in r["statuses"].items():
            if k not in ("converged", "converged_large_multipliers") and v:
                e[k] = e.get(k, 0) + v
    kinds = sorted({k for e in failures.values() for k in e})
    total = sum(sum(e.values()) for e in failures.values())
    solves = sum(r["problems"] for r in rows)
    print(f"\nFailure reasons (Table I), {total} failed solves of {solves}:\n")
    print("| Hessian | failures | " + " | ".join(kinds) + " |")
    print("|---|---|" + "---|" * len(kinds))
    for h, e in failures.items():
        n = sum(e.values())
        shares = " | ".join(f"{100 * e.get(k, 0) / n:.0f}%" if n else "-" for k in kinds)
        print(f"| {h} | {n} | {shares} |")


if __name__ == "__main__":
    main()
