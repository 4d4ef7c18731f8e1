#!/usr/bin/env python3
"""The batch benchmark (benchmarks/batch) through `postura.solve_many`: postures per
second on the problem lines of benchmarks/batch/make_problems.py.

Each line becomes a `postura.Scenario` of benchmarks/batch/talos_two_feet.toml with the
line's feet targets (`set_contact`) and a start perturbed from half-sitting by the line's
seed (`set_initial_joints`). Python's `random` draws the perturbation, not the command
line's generator, so the starts (and hence some outcomes) differ from
`postura solve --batch` on the same file. The wall time covers the scenario edits and the
`solve_many` call (which parses every edited scenario, robot loading included).

    python benchmarks/python/batch_solve_many.py --n 200 --threads 2
    python benchmarks/python/batch_solve_many.py --max-restoration-iterations 50 --restoration-stall 10 --no-retry
"""

import argparse
import json
import os
import pathlib
import random
import statistics
import subprocess
import sys
import tempfile
import time

import postura

REPO = pathlib.Path(__file__).resolve().parents[2]
BATCH = REPO / "benchmarks/batch"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    shared = pathlib.Path(os.environ.get("POSTURA_SHARED", REPO.parent / "shared"))
    ap.add_argument("--robots", default=str(shared / "robots"))
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-restoration-iterations", type=int,
                    help="restoration budget of every attempt (as `postura solve --max-restoration-iterations`)")
    ap.add_argument("--restoration-stall", type=int,
                    help="restoration stall window of every attempt (as `postura solve --restoration-stall`)")
    ap.add_argument("--no-retry", action="store_true", help="no fallback attempt (as `postura solve --no-retry`)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        path = pathlib.Path(d) / "problems.jsonl"
        subprocess.run([sys.executable, str(BATCH / "make_problems.py"), "--n", str(args.n), "--out", str(path)],
                       check=True)
        lines = [json.loads(l) for l in path.read_text().splitlines() if l.strip()]
    toml = BATCH / "talos_two_feet.toml"
    robots = pathlib.Path(args.robots)
    talos = postura.Robot.from_urdf(robots / "talos_data/robots/talos_reduced.urdf",
                                    robots / "talos_data/srdf/talos.srdf")
    names = talos.joint_names
    half = talos.reference_posture("half_sitting")[7:]
    limits = talos.joint_limits
    print(f"postura {postura.__version__}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    t0 = time.perf_counter()
    scenarios = []
    for line in lines:
        s = postura.Scenario.from_file(toml, robots=str(robots))
        for name, t in line["targets"].items():
            s.set_contact(name, position=t["position"], rotation_wxyz=t["rotation_wxyz"])
        rng = random.Random(line["seed"])
        p = line["perturbation"]
        start = {}
        for name, x in zip(names, half):
            lo, hi = limits[name][0], limits[name][1]
            x = float(x) + rng.uniform(-p, p)
            start[name] = min(max(x, lo), hi) if lo <= hi else x
        s.set_initial_joints(start)
        solver = {}
        if args.max_restoration_iterations is not None:
            solver["max_restoration_iterations"] = args.max_restoration_iterations
        if args.restoration_stall is not None:
            solver["restoration_stall_window"] = args.restoration_stall
        if args.no_retry:
            solver["fallback"] = []
        if solver:
            s.set_solver(**solver)
        scenarios.append(s)
    t1 = time.perf_counter()
    sols = postura.solve_many(scenarios, threads=args.threads)
    t2 = time.perf_counter()
    ok = [s for s in sols if s.converged and (s.verification or {}).get("verified")]
    wall = t2 - t0
    print(f"{len(sols)} problems, {args.threads} threads: {wall:.2f} s wall ({t1 - t0:.2f} s building the "
          f"scenarios, {t2 - t1:.2f} s in solve_many), {len(sols) / wall:.1f} postures/s; "
          f"{len(ok)} converged and verified ({100 * len(ok) / max(1, len(sols)):.1f}%), "
          f"median solve {1e3 * statistics.median(s.solve_time for s in ok):.2f} ms, "
          f"sum of solve times {sum(s.solve_time for s in sols):.2f} s")


if __name__ == "__main__":
    main()
