#!/usr/bin/env python3
"""A batch of posture problems spread over Ray workers.

Each problem is the built-in humanoid of the default scenario with its hand on a wall at
a different distance (or, with --scenario FILE, that scenario with its first fixed
contact moved around its position). The driver sends chunks of problems to Ray tasks;
each task solves its chunk with postura.solve_many on one thread and returns the result
dicts (the JSON of `postura solve --out`). Results are collected as they finish, and the
throughput is printed at the end.

Local cluster (started by ray.init() with --workers CPUs):
    python examples/python/ray_batch.py --workers 2 --problems 20
Existing cluster (every node has the `postura` package installed, docs/python.md):
    python examples/python/ray_batch.py --address ray://HEAD:10001 --problems 10000
"""

import argparse
import json
import time

import ray

import postura


def make_problems(n, scenario=None, robots=None):
    """`n` posture problems (postura.Scenario objects, picklable)."""
    out = []
    for i in range(n):
        u = i / max(n - 1, 1)
        if scenario is None:
            s = postura.Scenario()
            s.set_object("wall", point=[0.0, -0.42 - 0.06 * u, 0.0])
        else:
            s = postura.Scenario.from_file(scenario, robots=robots)
            fixed = [c for c in s["contact"] if c.get("type") == "fixed"]
            if fixed:
                x, y, z = fixed[0]["position"]
                s.set_contact(fixed[0]["name"], position=[x - 0.05 + 0.1 * u, y, z - 0.05 + 0.1 * u])
        out.append(s)
    return out


@ray.remote(num_cpus=1)
def solve_chunk(first, scenarios):
    """Solves a chunk on one worker; returns (index of its first problem, result dicts)."""
    t0 = time.perf_counter()
    sols = postura.solve_many(scenarios, threads=1)
    return first, [s.to_dict() for s in sols], time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--address", help="Ray cluster address (default: start a local cluster)")
    ap.add_argument("--workers", type=int, default=2, help="CPUs of the local cluster (default 2)")
    ap.add_argument("--problems", type=int, default=20)
    ap.add_argument("--chunk", type=int, default=2, help="problems per Ray task (default 2)")
    ap.add_argument("--scenario", help="a scenario file to vary instead of the default")
    ap.add_argument("--robots", help="robots root folder of the scenario")
    ap.add_argument("--out", help="write the results (JSON list, input order) here")
    args = ap.parse_args()

    if args.address:
        ray.init(address=args.address)
    else:
        ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
    cpus = int(ray.cluster_resources().get("CPU", 0))
    problems = make_problems(args.problems, args.scenario, args.robots)

    t0 = time.perf_counter()
    pending = [
        solve_chunk.remote(i, problems[i : i + args.chunk]) for i in range(0, len(problems), args.chunk)
    ]
    results = [None] * len(problems)
    busy = 0.0
    done = 0
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        first, dicts, seconds = ray.get(ready[0])
        busy += seconds
        for k, d in enumerate(dicts):
            results[first + k] = d
            done += 1
            print(f"[{done}/{len(problems)}] problem {first + k}: {d['status']}, "
                  f"{d['iterations']} iterations, {1e3 * d['solve_time_s']:.1f} ms", flush=True)
    wall = time.perf_counter() - t0
    converged = sum(r["status"] == "converged" for r in results)
    print(f"{len(problems)} problems on {cpus} CPUs in {wall:.2f} s: {len(problems) / wall:.1f} problems/s "
          f"({converged} converged; {busy:.2f} s of solving in the tasks)")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f)
    ray.shutdown()
    return 0 if converged == len(problems) else 1


if __name__ == "__main__":
    raise SystemExit(main())
