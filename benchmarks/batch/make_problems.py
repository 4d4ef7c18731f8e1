#!/usr/bin/env python3
"""Writes the batch benchmark's problem lines: Talos on both feet (talos_two_feet.toml),
each line with its own feet placements on the ground (stance width, step, yaw) and its
own start (half-sitting moved by a seeded perturbation of every joint)."""
import argparse
import json
import math
import random

parser = argparse.ArgumentParser()
parser.add_argument("--n", type=int, default=1000)
parser.add_argument("--seed", type=int, default=2018)
parser.add_argument("--scenario", default="talos_two_feet.toml")
parser.add_argument("--out", required=True)
parser.add_argument("--perturbation", type=float, default=0.05)
args = parser.parse_args()

rng = random.Random(args.seed)


def yaw(a):
    return [math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)]


with open(args.out, "w") as f:
    for k in range(args.n):
        half_width = rng.uniform(0.075, 0.12)
        step = rng.uniform(-0.08, 0.08)
        line = {
            "id": k,
            "scenario": args.scenario,
            "seed": k,
            "perturbation": args.perturbation,
            "targets": {
                "left_foot": {"position": [step / 2, half_width, 0.0],
                              "rotation_wxyz": yaw(rng.uniform(-0.2, 0.2))},
                "right_foot": {"position": [-step / 2, -half_width, 0.0],
                               "rotation_wxyz": yaw(rng.uniform(-0.2, 0.2))},
            },
        }
        f.write(json.dumps(line) + "\n")
