#!/usr/bin/env python3
"""IPOPT (through CasADi) on the posture problems of a `postura bench postures --export` file.

The formulation is built from the export's own description and the robot's URDF:
  variables  base translation t (3), base quaternion (w, x, y, z) with |quat|^2 = 1, joints q
             (URDF limits as bounds), and per contact its forces in N, world (a sole's 4
             corner forces, a gripper's force and couple about the contact frame origin);
  contacts   each contact frame (link frame translated by frame_offset) at its target:
             position rows and the rotation vector log(R_T^T R_F) = 0, as Postura writes it;
  statics    the base's Newton-Euler equations under gravity (0, 0, -9.81) and the contact
             wrenches, and the joint torques tau = -(J^T w + g(q)) within the URDF efforts;
  friction   the inscribed 4-face pyramid of every corner force about the target's z axis,
             faces along its x and y axes: mu cos(pi/4) f.z >= +-f.x, +-f.y;
  collision  every listed self-collision pair of capsules at least self_collision_margin
             apart (closed-form segment-segment distance);
  cost       sum (q - reference)^2 + 1e-5 sum of squared force components (cost 'posture').
Rotations use quat/|quat|. Exact Hessians (CasADi's automatic differentiation), IPOPT's
default options and linear solver (MUMPS), but for honor_original_bounds = yes (the joint limits
hold at the answer, not only within IPOPT's relaxation of 1e-8); every solve starts from the export's starting
configuration and initial forces. The time is the solver call's (construction excluded).

Writes one record per solve (JSON lines, the layout of `postura bench postures --records`,
"hessian": "ipopt"): `postura bench check-postures --export FILE --records OUT` then runs
Postura's verifier on every answer, so that a success means the same for both solvers.

Usage: postures_ipopt.py EXPORT --out RECORDS [--contacts 2,3,4] [--fractions 1.0,0.6]
"""
import argparse
import json
import math
import sys
import time
import xml.etree.ElementTree as ET

import casadi as ca
import numpy as np

GRAVITY = np.array([0.0, 0.0, -9.81])


# ------------------------------------------------------------------------------------------
# Robot: the URDF tree.


def floats(text, default):
    return [float(v) for v in text.split()] if text else list(default)


def rpy_matrix(rpy):
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


class Robot:
    """Links (mass, CoM) and joints (origin, axis, limits) of a URDF, in tree order."""

    def __init__(self, path, joint_names):
        root = ET.parse(path).getroot()
        self.mass, self.com = {}, {}
        for link in root.findall("link"):
            name = link.get("name")
            inertial = link.find("inertial")
            m, c = 0.0, np.zeros(3)
            if inertial is not None and inertial.find("mass") is not None:
                m = float(inertial.find("mass").get("value"))
                o = inertial.find("origin")
                if o is not None:
                    c = np.array(floats(o.get("xyz"), [0, 0, 0]))
            self.mass[name], self.com[name] = m, c
        self.joints = {}
        children = set()
        for j in root.findall("joint"):
            o = j.find("origin")
            xyz = floats(o.get("xyz") if o is not None else None, [0, 0, 0])
            rpy = floats(o.get("rpy") if o is not None else None, [0, 0, 0])
            axis = j.find("axis")
            limit = j.find("limit")
            kind = j.get("type")
            child = j.find("child").get("link")
            children.add(child)
            self.joints[child] = {
                "name": j.get("name"),
                "type": kind,
                "parent": j.find("parent").get("link"),
                "xyz": np.array(xyz),
                "rot": rpy_matrix(rpy),
                "axis": np.array(floats(axis.get("xyz") if axis is not None else None, [1, 0, 0])),
                "lower": float(limit.get("lower", "-inf")) if limit is not None else -np.inf,
                "upper": float(limit.get("upper", "inf")) if limit is not None else np.inf,
                "effort": float(limit.get("effort", "inf")) if limit is not None else np.inf,
            }
        roots = [n for n in self.mass if n not in children]
        if len(roots) != 1:
            raise SystemExit(f"{path}: expected one root link, found {roots}")
        self.root = roots[0]
        self.index = {n: i for i, n in enumerate(joint_names)}
        self.joints_by_name = {j["name"]: j for j in self.joints.values()}
        for child, j in self.joints.items():
            if j["type"] in ("revolute", "continuous", "prismatic"):
                if j["name"] not in self.index:
                    raise SystemExit(f"{path}: joint '{j['name']}' is not in the export's joint_names")
                if j["type"] == "continuous":
                    j["lower"], j["upper"] = -np.inf, np.inf
            elif j["type"] != "fixed":
                raise SystemExit(f"{path}: joint '{j['name']}' of type {j['type']} is not supported")
        self.order = []  # links, parents first
        kids = {}
        for child, j in self.joints.items():
            kids.setdefault(j["parent"], []).append(child)
        stack = [self.root]
        while stack:
            n = stack.pop()
            self.order.append(n)
            stack.extend(reversed(kids.get(n, [])))
        self.children = kids


def axis_rotation(axis, angle):
    """Rodrigues' rotation about a fixed unit axis by a symbolic angle."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return ca.DM(np.eye(3)) + ca.sin(angle) * ca.DM(k) + (1 - ca.cos(angle)) * ca.DM(k @ k)


def quat_rotation(u):
    w, x, y, z = u[0], u[1], u[2], u[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def matrix_quat(r):
    """(w, x, y, z) of a rotation matrix (NumPy)."""
    t = np.trace(r)
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (r[j, i] + r[i, j]) / s
        v[k] = (r[k, i] + r[i, k]) / s
        q = [(r[k, j] - r[j, k]) / s] + v
    return np.array(q)


def kinematics(robot, t, rot, q):
    """World placement of every link and, per movable joint, its world axis, its origin and
    the links below it."""
    place = {robot.root: (rot, t)}
    joint_frames = {}
    below = {}
    for link in robot.order[1:]:
        j = robot.joints[link]
        pr, pp = place[j["parent"]]
        r = ca.mtimes(pr, ca.DM(j["rot"]))
        p = pp + ca.mtimes(pr, ca.DM(j["xyz"]))
        if j["type"] in ("revolute", "continuous"):
            qi = q[robot.index[j["name"]]]
            joint_frames[j["name"]] = ("revolute", ca.mtimes(r, ca.DM(j["axis"])), p)
            r = ca.mtimes(r, axis_rotation(j["axis"] / np.linalg.norm(j["axis"]), qi))
        elif j["type"] == "prismatic":
            qi = q[robot.index[j["name"]]]
            a = ca.mtimes(r, ca.DM(j["axis"] / np.linalg.norm(j["axis"])))
            joint_frames[j["name"]] = ("prismatic", a, p)
            p = p + a * qi
        place[link] = (r, p)
    for link in reversed(robot.order):
        sub = {link}
        for c in robot.children.get(link, []):
            sub |= below[c]
        below[link] = sub
    subtree = {}
    for child, j in robot.joints.items():
        if j["name"] in joint_frames:
            subtree[j["name"]] = below[child]
    return place, joint_frames, subtree


def rotation_log(a):
    """The rotation vector of a rotation matrix a (CasADi): theta/sin(theta) times the vee of
    (a - a^T)/2, with a series near theta = 0 so that it is smooth there."""
    v = 0.5 * ca.vertcat(a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1])
    c = 0.5 * (a[0, 0] + a[1, 1] + a[2, 2] - 1)
    w = ca.dot(v, v)  # sin^2(theta)
    s = ca.sqrt(ca.fmax(w, 1e-300))
    exact = ca.atan2(s, c) / s
    series = (1 - w / (3 * c * c)) / c  # atan(s/c)/s to first order in w, c ~ 1
    return ca.if_else(ca.logic_and(w < 1e-8, c > 0), series, exact) * v


def segment_distance(p1, q1, p2, q2):
    """Distance between the segments [p1, q1] and [p2, q2] (CasADi points); the closest
    parameters in closed form, clamped to [0, 1]."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = ca.dot(d1, d1), ca.dot(d2, d2), ca.dot(d2, r)
    c, b = ca.dot(d1, r), ca.dot(d1, d2)
    clamp = lambda x: ca.fmin(ca.fmax(x, 0), 1)
    denom = a * e - b * b
    s = ca.if_else(denom > 1e-12 * a * e, clamp((b * f - c * e) / denom), 0)
    t = (b * s + f) / e
    s = ca.if_else(t < 0, clamp(-c / a), ca.if_else(t > 1, clamp((b - c) / a), s))
    t = clamp(t)
    d = p1 + d1 * s - p2 - d2 * t
    return ca.sqrt(ca.dot(d, d) + 1e-16)


def point_segment_distance(p, a, b):
    d = b - a
    t = ca.fmin(ca.fmax(ca.dot(p - a, d) / ca.dot(d, d), 0), 1)
    x = a + d * t - p
    return ca.sqrt(ca.dot(x, x) + 1e-16)


def capsule_distance(ca1, ca2, place):
    """Distance between two capsules {link, a, b, radius} at the placements `place`."""
    ends = []
    for cap in (ca1, ca2):
        r, p = place[cap["link"]]
        ends.append((p + ca.mtimes(r, ca.DM(cap["a"])), p + ca.mtimes(r, ca.DM(cap["b"]))))
    sphere = [np.allclose(cap["a"], cap["b"]) for cap in (ca1, ca2)]
    (a1, b1), (a2, b2) = ends
    if sphere[0] and sphere[1]:
        d = a1 - a2
        dist = ca.sqrt(ca.dot(d, d) + 1e-16)
    elif sphere[0]:
        dist = point_segment_distance(a1, a2, b2)
    elif sphere[1]:
        dist = point_segment_distance(a2, a1, b1)
    else:
        dist = segment_distance(a1, b1, a2, b2)
    return dist - ca1["radius"] - ca2["radius"]


# ------------------------------------------------------------------------------------------
# The problem.


def build(export, robot, problem):
    nq = len(export["joint_names"])
    t = ca.SX.sym("t", 3)
    u = ca.SX.sym("quat", 4)
    q = ca.SX.sym("q", nq)
    rot = quat_rotation(u / ca.norm_2(u))
    place, joint_frames, subtree = kinematics(robot, t, rot, q)
    g, lbg, ubg = [], [], []

    def row(expr, lo, hi):
        g.append(expr)
        lbg.extend([lo] * expr.numel())
        ubg.extend([hi] * expr.numel())

    row(ca.dot(u, u), 1.0, 1.0)
    forces, wrenches = [], []  # wrenches: (link, [(point, force)], couple)
    for tg in problem["targets"]:
        r, p = place[tg["link"]]
        origin = p + ca.mtimes(r, ca.DM(tg["frame_offset"]))
        target_r = np.array(tg["rotation"]).reshape(3, 3, order="F")
        row(origin - ca.DM(tg["position"]), 0.0, 0.0)
        row(rotation_log(ca.mtimes(ca.DM(target_r.T), r)), 0.0, 0.0)
        if tg["unilateral"]:
            f = ca.SX.sym(f"f_{tg['name']}", 12)
            a, b = tg["sole"]
            corners = [(a, b), (-a, b), (-a, -b), (a, -b)]
            x_t, y_t, z_t = (ca.DM(target_r[:, k]) for k in range(3))
            apothem = tg["friction"] * math.cos(math.pi / 4)
            points = []
            for k, (ca_, cb_) in enumerate(corners):
                fk = f[3 * k : 3 * k + 3]
                fz, fx, fy = ca.dot(fk, z_t), ca.dot(fk, x_t), ca.dot(fk, y_t)
                row(fz, 0.0, np.inf)
                for face in (fx, fy, -fx, -fy):
                    row(apothem * fz - face, 0.0, np.inf)
                points.append((origin + ca.mtimes(r, ca.DM([ca_, cb_, 0.0])), fk))
            wrenches.append((tg["link"], points, ca.DM.zeros(3)))
        else:
            f = ca.SX.sym(f"w_{tg['name']}", 6)
            wrenches.append((tg["link"], [(origin, f[:3])], f[3:]))
        forces.append(f)
    # Static equilibrium of the base: the resultant wrench about the world origin.
    total_mass = sum(robot.mass.values())
    com = sum(robot.mass[n] * (place[n][1] + ca.mtimes(place[n][0], ca.DM(robot.com[n]))) for n in robot.order)
    force = ca.DM(total_mass * GRAVITY)
    moment = ca.cross(com, ca.DM(GRAVITY))
    for _, points, couple in wrenches:
        for p, fk in points:
            force = force + fk
            moment = moment + ca.cross(p, fk)
        moment = moment + couple
    row(force, 0.0, 0.0)
    row(moment, 0.0, 0.0)
    # Joint torques tau = -(generalized force of gravity and contacts) within the efforts.
    link_com = {n: place[n][1] + ca.mtimes(place[n][0], ca.DM(robot.com[n])) for n in robot.order}
    for child, jt in robot.joints.items():
        name = jt["name"]
        if name not in joint_frames:
            continue
        kind, z, o = joint_frames[name]
        sub = subtree[name]
        lever = (lambda x: ca.cross(z, x - o)) if kind == "revolute" else (lambda x: z)
        gen = 0
        for n in sub:
            if robot.mass[n] > 0:
                gen = gen + robot.mass[n] * ca.dot(lever(link_com[n]), ca.DM(GRAVITY))
        for link, points, couple in wrenches:
            if link in sub:
                for p, fk in points:
                    gen = gen + ca.dot(lever(p), fk)
                if kind == "revolute":
                    gen = gen + ca.dot(z, couple)
        effort = jt["effort"]
        row(-gen, -effort, effort)
    # Self-collision pairs.
    caps = {}
    for c in export["collision_capsules"]:
        caps.setdefault(c["link"], []).append(c)
    for la, lb in problem["self_collision_pairs"]:
        for c1 in caps.get(la, []):
            for c2 in caps.get(lb, []):
                row(capsule_distance(c1, c2, place), export["self_collision_margin"], np.inf)
    cost = 0
    if export["cost"] == "posture":
        ref = np.array(export["reference_configuration"][12:])
        cost = ca.sumsqr(q - ca.DM(ref)) + 1e-5 * sum(ca.sumsqr(f) for f in forces)
    x = ca.vertcat(t, u, q, *forces)
    lower = [robot.joints_by_name[n]["lower"] for n in export["joint_names"]]
    upper = [robot.joints_by_name[n]["upper"] for n in export["joint_names"]]
    nf = sum(f.numel() for f in forces)
    lbx = np.concatenate([np.full(7, -np.inf), lower, np.full(nf, -np.inf)])
    ubx = np.concatenate([np.full(7, np.inf), upper, np.full(nf, np.inf)])
    nlp = {"x": x, "f": cost, "g": ca.vertcat(*g)}
    return nlp, np.array(lbg), np.array(ubg), lbx, ubx


def start_point(problem, start):
    cfg = np.array(start["configuration"])
    quat = matrix_quat(cfg[3:12].reshape(3, 3, order="F"))
    forces = [np.array(c["forces"]) for c in problem["initial_forces"]]
    return np.concatenate([cfg[:3], quat, cfg[12:], *forces])


def recorded(xs, problem, nq):
    quat = xs[3:7] / np.linalg.norm(xs[3:7])
    r = np.array(ca.DM(quat_rotation(quat)))
    cfg = list(xs[:3]) + list(r.reshape(9, order="F")) + list(xs[7 : 7 + nq])
    contacts, at = [], 7 + nq
    for tg in problem["targets"]:
        k = 12 if tg["unilateral"] else 6
        contacts.append({"name": tg["name"], "forces": list(xs[at : at + k])})
        at += k
    return {"configuration": cfg, "contacts": contacts}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("export")
    ap.add_argument("--out", required=True, help="records (JSON lines)")
    ap.add_argument("--contacts", default=None, help="keep these numbers of contacts (comma-separated)")
    ap.add_argument("--fractions", default=None, help="keep these fractions (comma-separated)")
    ap.add_argument("--limit", type=int, default=None, help="first K problems per number of contacts")
    args = ap.parse_args()
    with open(args.export) as fh:
        export = json.load(fh)
    robot = Robot(export["source"], export["joint_names"])
    nq = len(export["joint_names"])
    keep_c = {int(c) for c in args.contacts.split(",")} if args.contacts else None
    keep_f = [float(f) for f in args.fractions.split(",")] if args.fractions else None
    index = {}
    with open(args.out, "w") as out:
        for problem in export["problems"]:
            c = problem["contacts"]
            k = index.get(c, 0)
            index[c] = k + 1
            if (keep_c and c not in keep_c) or (args.limit is not None and k >= args.limit):
                continue
            nlp, lbg, ubg, lbx, ubx = build(export, robot, problem)
            # IPOPT relaxes bounds by 1e-8 relative while it iterates; honor_original_bounds
            # (off by default since IPOPT 3.14) moves the answer back inside them.
            opts = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "honor_original_bounds": "yes"}}
            solver = ca.nlpsol("posture", "ipopt", nlp, opts)
            for start in problem["starts"]:
                if keep_f and not any(abs(start["fraction"] - f) < 1e-12 for f in keep_f):
                    continue
                x0 = start_point(problem, start)
                began = time.perf_counter()
                sol = solver(x0=x0, lbg=lbg, ubg=ubg, lbx=lbx, ubx=ubx)
                elapsed = time.perf_counter() - began
                stats = solver.stats()
                xs = np.array(sol["x"]).ravel()
                record = {
                    "contacts": c,
                    "problem": k,
                    "candidate": problem["candidate"],
                    "fraction": start["fraction"],
                    "hessian": "ipopt",
                    "status": stats["return_status"],
                    "converged": bool(stats["success"]),
                    "iterations": int(stats["iter_count"]),
                    "restoration_iterations": 0,
                    "time_s": elapsed,
                    "qp_time_s": 0.0,
                    "evaluation_time_s": 0.0,
                    "initial_distance": start["initial_distance"],
                    "solution": recorded(xs, problem, nq),
                }
                out.write(json.dumps(record) + "\n")
                out.flush()
                print(
                    f"{c} contacts, problem {k}, n = {start['fraction']}: {stats['return_status']}, "
                    f"{stats['iter_count']} iterations, {elapsed * 1e3:.1f} ms",
                    file=sys.stderr,
                )


if __name__ == "__main__":
    main()
