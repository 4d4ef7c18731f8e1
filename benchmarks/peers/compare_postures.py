#!/usr/bin/env python3
"""The posture benchmark against a peer, cell by cell, from the two record files of one run.

Both files are records in the layout of `postura bench postures --records` (the peer's checked
by `postura bench check-postures`, so that a success is "converged and verified" for both).
Per (contacts, fraction): each solver's success rate, median time over its successes, the ratio
of the medians (peer / Postura), and the median of the per-problem ratios over the problems
both solved. Prints a Markdown table.

Usage: compare_postures.py POSTURA_RECORDS PEER_RECORDS [--robot NAME]
"""
import argparse
import json
import statistics


def load(path):
    with open(path) as fh:
        return [json.loads(line) for line in fh if line.strip()]


def success(r):
    return r["converged"] and r.get("verified", False)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("postura")
    ap.add_argument("peer")
    ap.add_argument("--robot", default="")
    args = ap.parse_args()
    ours, theirs = load(args.postura), load(args.peer)
    label = theirs[0]["hessian"] if theirs else "peer"
    key = lambda r: (r["contacts"], r["fraction"])
    cells = sorted({key(r) for r in ours} & {key(r) for r in theirs}, key=lambda k: (k[0], -k[1]))
    name = f"{args.robot} " if args.robot else ""
    print(f"| {name}contacts | n | Postura success | {label} success | Postura median | {label} median | ratio of medians | median paired ratio |")
    print("|---|---|---|---|---|---|---|---|")
    ms = lambda v: f"{1e3 * v:.1f} ms"
    for c, f in cells:
        a = {r["problem"]: r for r in ours if key(r) == (c, f)}
        b = {r["problem"]: r for r in theirs if key(r) == (c, f)}
        ta = [r["time_s"] for r in a.values() if success(r)]
        tb = [r["time_s"] for r in b.values() if success(r)]
        both = [b[p]["time_s"] / a[p]["time_s"] for p in a if p in b and success(a[p]) and success(b[p])]
        sa = f"{100 * len(ta) / len(a):.0f}% ({len(ta)}/{len(a)})"
        sb = f"{100 * len(tb) / len(b):.0f}% ({len(tb)}/{len(b)})"
        ma = statistics.median(ta) if ta else None
        mb = statistics.median(tb) if tb else None
        ratio = f"{mb / ma:.1f}×" if ma and mb else "-"
        paired = f"{statistics.median(both):.1f}× ({len(both)})" if both else "-"
        print(f"| {c} | {f:.1f} | {sa} | {sb} | {ms(ma) if ma else '-'} | {ms(mb) if mb else '-'} | {ratio} | {paired} |")


if __name__ == "__main__":
    main()
