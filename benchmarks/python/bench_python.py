#!/usr/bin/env python3
"""Python overhead of postura.solve, and solve_many throughput (docs/python.md).

1. The Talos four-contact example (examples/talos_four_contacts.toml): `postura.solve`
   timed from Python (the call, the GIL release, the Solution object) against the same
   solve timed inside Rust (`postura._postura._rust_solve_times`: a copy of the parsed
   problem description, problem building, solve, solution read-out), interleaved in one
   run; medians. Both reuse the scenario parsed once.
2. `solve_many` on `--batch` variants of it (the grippers moved) with `--threads` threads,
   against a Python loop of single solves of the same problems; medians of `--rounds`.

Run with a release build of the package:
    pip install . && python benchmarks/python/bench_python.py --robots ../shared/robots
"""

import argparse
import os
import pathlib
import statistics
import time

import postura
from postura import _postura

REPO = pathlib.Path(__file__).resolve().parents[2]


def talos(robots):
    return postura.Scenario.from_file(REPO / "examples/talos_four_contacts.toml", robots=robots)


def variants(n, robots):
    out = []
    for i in range(n):
        u = i / max(n - 1, 1)
        s = talos(robots)
        s.set_contact("left_gripper", position=[0.25 + 0.1 * u, 0.4, 0.85 + 0.1 * u])
        s.set_contact("right_gripper", position=[0.35 - 0.1 * u, -0.4, 0.95 - 0.1 * u])
        out.append(s)
    return out


def overhead(robots, repeats):
    s = talos(robots)
    for _ in range(5):  # warm-up, and the parse is kept
        postura.solve(s)
    py, rs = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sol = postura.solve(s)
        py.append(time.perf_counter() - t0)
        rs.extend(_postura._rust_solve_times(s, 1))
    assert sol.converged
    mp, mr = statistics.median(py), statistics.median(rs)
    print(f"talos_four_contacts ({sol.iterations} iterations), {repeats} interleaved solves each:")
    print(f"  postura.solve from Python : median {1e3 * mp:.3f} ms (min {1e3 * min(py):.3f})")
    print(f"  the same solve inside Rust: median {1e3 * mr:.3f} ms (min {1e3 * min(rs):.3f})")
    print(f"  Python overhead: {100 * (mp / mr - 1):+.2f}% of the median ({1e6 * (mp - mr):+.1f} us)")


def throughput(robots, batch, threads, rounds):
    problems = variants(batch, robots)
    postura.solve_many(problems, threads=threads)  # warm-up, parses kept
    loop, many = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        singles = [postura.solve(s) for s in problems]
        loop.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sols = postura.solve_many(problems, threads=threads)
        many.append(time.perf_counter() - t0)
    assert [a.iterations for a in singles] == [b.iterations for b in sols]
    ok = sum(s.converged for s in sols)
    ml, mm = statistics.median(loop), statistics.median(many)
    print(f"{batch} Talos problems ({ok} converged), medians of {rounds} rounds:")
    print(f"  Python loop of postura.solve: {ml:.3f} s, {batch / ml:.1f} problems/s")
    print(f"  postura.solve_many, {threads} threads: {mm:.3f} s, {batch / mm:.1f} problems/s ({ml / mm:.2f}x)")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    shared = pathlib.Path(os.environ.get("POSTURA_SHARED", REPO.parent / "shared"))
    ap.add_argument("--robots", default=str(shared / "robots"))
    ap.add_argument("--repeats", type=int, default=101)
    ap.add_argument("--batch", type=int, default=40)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    print(f"postura {postura.__version__}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    overhead(args.robots, args.repeats)
    throughput(args.robots, args.batch, args.threads, args.rounds)


if __name__ == "__main__":
    main()
