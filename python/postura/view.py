"""A live 3D view of a posture result in the browser (viser), the extra ``postura[viewer]``.

``postura.view(result)`` or ``python -m postura.view RESULT.json [--port P] [--host H]
[--robots DIR]`` starts a viser server showing the result: the robots posed by the
result's base and joints (their visual geometry from the robot file: STL, COLLADA and OBJ
meshes and primitives; a link without visual elements shows its collision elements, and a
link whose geometry cannot be used is drawn as its collision capsule),
the contact frames, the contact forces as arrows scaled by magnitude, the friction cones,
the centre of mass and its ground projection, the support polygon and the environment's
objects and surfaces. It reads the result JSON as ``postura render`` does
(docs/formats.md, "Posture result").

viser and trimesh are imported when a view is built, so ``import postura`` works without
them.
"""

import argparse
import json
import math
import os
import pathlib
import sys
import time
import types

import numpy as np

#: The robots' colour (an orange no other element uses, so that a picture shows where the
#: robot is).
ROBOT_COLOR = (255, 110, 0)
FORCE_COLOR = (30, 80, 230)
CONE_COLOR = (90, 200, 230)
FRAME_COLOR = (40, 40, 40)
COM_COLOR = (0, 170, 60)
SUPPORT_COLOR = (0, 150, 60)
OBJECT_COLOR = (150, 150, 160)
PLANE_COLOR = (205, 205, 210)

#: Height (m) above the lowest upward contact point within which contact points count in
#: the support polygon (as ``postura render``).
SUPPORT_LEVEL = 0.02


def _need(module, what):
    try:
        return __import__(module)
    except ImportError as e:
        raise ImportError(
            f"postura.view needs {what} (pip install 'postura[viewer]'): {e}"
        ) from None


# ---------------------------------------------------------------------------------------
# Reading the result


def load_result(result):
    """The result as a dict and the folder relative robot paths are also looked up in:
    ``result`` is a ``postura.Solution``, a dict of the result JSON, or the path of a file
    written by ``postura solve --out``."""
    if isinstance(result, dict):
        return result, None
    if hasattr(result, "to_json"):
        return json.loads(result.to_json()), None
    if isinstance(result, (str, os.PathLike)):
        p = pathlib.Path(result)
        with open(p, encoding="utf-8") as f:
            return json.load(f), p.resolve().parent
    raise TypeError(
        "result: expected a postura.Solution, a dict of the result JSON or a path, "
        f"got {type(result).__name__}"
    )


def _vec(v, at, n=3):
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ValueError(f"{at}: expected {n} numbers, got {v!r}")
    try:
        a = np.array([float(x) for x in v])
    except (TypeError, ValueError):
        raise ValueError(f"{at}: expected {n} finite numbers, got {v!r}") from None
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{at}: expected {n} finite numbers, got {v!r}")
    return a


def _opt_vec(d, key, at):
    v = d.get(key)
    return None if v is None else _vec(v, f"{at}.{key}")


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else None


def _orthonormal_pair(n):
    """Two unit vectors completing ``n`` (unit) to a right-handed basis."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = _unit(a - n * np.dot(n, a))
    return e1, np.cross(n, e1)


def _rotation_wxyz(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _wxyz_of(r):
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    t = np.trace(r)
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + r[i, i] - r[j, j] - r[k, k], 1e-12))
        q = [0.0] * 4
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def _rotation_z_to(d):
    """A rotation taking +z to the unit vector ``d``."""
    e1, e2 = _orthonormal_pair(d)
    return np.column_stack([e1, e2, d])


def _robot_roots(robots):
    roots = []
    if robots is not None:
        roots.append(pathlib.Path(robots))
    elif os.environ.get("POSTURA_ROBOTS"):
        roots.append(pathlib.Path(os.environ["POSTURA_ROBOTS"]))
    elif os.environ.get("POSTURA_SHARED"):
        roots.append(pathlib.Path(os.environ["POSTURA_SHARED"]) / "robots")
    return roots


def resolve_robot(source, robots=None, result_dir=None):
    """The robot file of a result's ``urdf`` field: a ``builtin:`` name as is; an absolute
    path; else the first of ``robots/PATH`` (default ``$POSTURA_ROBOTS``, else
    ``$POSTURA_SHARED/robots``), the result file's folder and the working directory."""
    if source.startswith("builtin:"):
        return source
    p = pathlib.Path(source)
    if p.is_absolute():
        candidates = [p]
    else:
        roots = _robot_roots(robots) + ([result_dir] if result_dir else [])
        candidates = [r / p for r in roots] + [p]
    for c in candidates:
        if c.is_file():
            return str(c)
    looked = ", ".join(str(c) for c in candidates)
    raise FileNotFoundError(f"robot file {source!r} not found (looked for {looked}; give --robots DIR)")


# ---------------------------------------------------------------------------------------
# Meshes


def _element_mesh(trimesh, postura, e):
    """The trimesh of one geometry element (``Robot.geometry``) in its link's frame."""
    kind = e["type"]
    if kind == "box":
        m = trimesh.creation.box(extents=2.0 * np.asarray(e["half_extents"]))
    elif kind == "cylinder":
        m = trimesh.creation.cylinder(radius=e["radius"], height=e["length"], sections=24)
    elif kind == "capsule":
        m = trimesh.creation.capsule(height=e["length"], radius=e["radius"], count=[12, 12])
    elif kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=2, radius=e["radius"])
    elif kind == "mesh":
        if e.get("path") is None:
            raise ValueError(e.get("error") or f"mesh {e.get('uri')!r} not found")
        m = _read_mesh_file(trimesh, postura, e["path"])
        m.apply_transform(np.diag([*np.asarray(e["scale"], dtype=float), 1.0]))
    else:
        raise ValueError(f"unknown geometry type {kind!r}")
    t = np.eye(4)
    t[:3, :3] = e["rotation"]
    t[:3, 3] = e["translation"]
    m.apply_transform(t)
    return m


def _read_mesh_file(trimesh, postura, path):
    """A mesh file read by the library's reader (the one that builds the collision
    shapes: STL, COLLADA, OBJ, in metres with z up), else by trimesh."""
    try:
        v, f = postura.read_mesh(path)
        if len(f) == 0:
            raise ValueError(f"{path}: no triangles")
        return trimesh.Trimesh(vertices=v, faces=f, process=False)
    except ValueError as first:
        try:
            m = trimesh.load(path, force="mesh")
        except Exception as e:  # trimesh raises many kinds
            raise ValueError(f"{first}; trimesh: {e}") from None
        if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
            raise ValueError(f"{first}; trimesh read no triangles") from None
        return m


def _capsule_mesh(trimesh, a, b, radius):
    """A capsule: the segment [a, b] swept by a ball of ``radius``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        m = trimesh.creation.icosphere(subdivisions=2, radius=radius)
        m.apply_translation(a)
        return m
    m = trimesh.creation.capsule(height=length, radius=radius, count=[12, 12])
    t = np.eye(4)
    t[:3, :3] = _rotation_z_to(d / length)
    t[:3, 3] = 0.5 * (a + b)
    m.apply_transform(t)
    return m


def _grid_mesh(points):
    """Triangles of a closed latitude-longitude grid of points (rows × columns, each row a
    closed loop; the first and last rows are the poles)."""
    rows, cols = points.shape[:2]
    faces = []
    for i in range(rows - 1):
        for k in range(cols):
            a, b = i * cols + k, i * cols + (k + 1) % cols
            c, d = a + cols, b + cols
            faces += [[a, b, d], [a, d, c]]
    return points.reshape(-1, 3), np.array(faces)


def _convex_hull(trimesh, points):
    try:
        return trimesh.convex.convex_hull(np.asarray(points, dtype=float))
    except ImportError:  # scipy absent
        return None


# ---------------------------------------------------------------------------------------
# The scene, independent of viser


class Scene:
    """What a view shows, read from a result: robots (per link its world placement and
    its mesh in the link frame), centres of mass, contacts, environment planes and solids,
    the support polygon. ``warnings`` lists what could not be drawn as the robot file
    says."""

    def __init__(self, result, robots=None, result_dir=None, shapes="visual"):
        import postura

        trimesh = _need("trimesh", "trimesh")
        if shapes not in ("visual", "capsules"):
            raise ValueError(f"shapes: expected 'visual' or 'capsules', got {shapes!r}")
        self.result = result
        self.warnings = []
        self.gravity = _vec(result.get("gravity_world", [0, 0, -9.81]), "gravity_world")
        up = _unit(-self.gravity)
        self.up = up if up is not None else np.array([0.0, 0.0, 1.0])
        if not isinstance(result.get("robots"), list):
            raise ValueError("robots: expected a list (is this a posture result?)")
        self.robots = [
            self._robot(postura, trimesh, r, i, robots, result_dir, shapes)
            for i, r in enumerate(result["robots"])
        ]
        self.contacts = [
            self._contact(c, f"contacts[{i}]") for i, c in enumerate(result.get("contacts") or [])
        ]
        self.planes, self.solids = [], []
        for i, o in enumerate(result.get("environment") or []):
            self._object(trimesh, o, f"environment[{i}]")
        self.support_polygon = self._support_polygon()
        self.ground_height = self._ground_height()
        self.trace = self._trace(result.get("trace"))

    def _robot(self, postura, trimesh, r, i, robots, result_dir, shapes):
        at = f"robots[{i}]"
        name = str(r.get("name", f"robot{i}"))
        fixed = bool(r.get("fixed_base", False))
        path = resolve_robot(str(r["urdf"]), robots, result_dir)
        model = postura.Robot.from_urdf(path, fixed_base=fixed)
        x, q = _configuration(model, r, at, fixed)
        poses = model.forward_kinematics(x)
        meshes = {}
        if shapes == "visual":
            # The visual elements; a link without any: its collision elements.
            visual = model.geometry("visual")
            with_visual = {e["link"] for e in visual}
            elements = visual + [e for e in model.geometry("collision") if e["link"] not in with_visual]
            for e in elements:
                try:
                    meshes.setdefault(e["link"], []).append(_element_mesh(trimesh, postura, e))
                except ValueError as err:
                    self.warnings.append(f"robot '{name}', link '{e['link']}': {err}")
                    meshes.setdefault(e["link"], [])
        for c in model.collision_capsules():
            if not meshes.get(c["link"]):
                if shapes == "visual" and c["link"] in meshes:
                    self.warnings.append(
                        f"robot '{name}', link '{c['link']}': drawn as its collision capsule"
                    )
                meshes[c["link"]] = [_capsule_mesh(trimesh, c["a"], c["b"], c["radius"])]
        links = {}
        for link, ms in meshes.items():
            if ms:
                m = ms[0] if len(ms) == 1 else trimesh.util.concatenate(ms)
                links[link] = (np.asarray(poses[link]), m)
        return {
            "name": name,
            "model": model,
            "fixed_base": fixed,
            "links": links,
            "com": np.asarray(model.com(x)),
            "mass": model.mass,
            "origins": np.array([np.asarray(p)[:3, 3] for p in poses.values()]),
            # The base's x axis: the front of most robots (REP 103).
            "front": _rotation_wxyz(np.asarray(q, dtype=float))[:, 0],
        }

    @staticmethod
    def _contact(c, at):
        corners = []
        for k, p in enumerate(c.get("point_forces") or []):
            pa = f"{at}.point_forces[{k}]"
            corners.append(
                (_vec(p["point_world"], f"{pa}.point_world"), _vec(p["force_world"], f"{pa}.force_world"))
            )
        normal = _opt_vec(c, "normal_world", at)
        return {
            "name": str(c.get("name", "?")),
            "point": _vec(c["point_world"], f"{at}.point_world"),
            "force": _vec(c["force_world"], f"{at}.force_world"),
            "torque": _opt_vec(c, "torque_world", at),
            "normal": None if normal is None else _unit(normal),
            "friction": c.get("friction_coefficient"),
            "corners": corners,
        }

    def _object(self, trimesh, o, at):
        name = str(o.get("name", "?"))
        kind = o.get("type")
        if kind == "plane":
            normal = _unit(_vec(o["normal"], f"{at}.normal"))
            if normal is None:
                raise ValueError(f"{at}.normal: zero normal")
            guess = _opt_vec(o, "x_axis", at)
            u = None if guess is None else _unit(guess - normal * np.dot(normal, guess))
            if u is None:
                u = _orthonormal_pair(normal)[0]
            half = o.get("half_extents")
            self.planes.append(
                {
                    "name": name,
                    "origin": _vec(o["point"], f"{at}.point"),
                    "normal": normal,
                    "axes": (u, np.cross(normal, u)),
                    "half_extents": None if half is None else _vec(half, f"{at}.half_extents", 2),
                }
            )
            return
        if kind == "sphere":
            c = _opt_vec(o, "center", at)
            m = trimesh.creation.icosphere(subdivisions=3, radius=float(o["radius"]))
            m.apply_translation(c if c is not None else np.zeros(3))
        elif kind == "capsule":
            m = _capsule_mesh(trimesh, _vec(o["a"], f"{at}.a"), _vec(o["b"], f"{at}.b"), float(o["radius"]))
        elif kind == "box":
            m = trimesh.creation.box(extents=2.0 * _vec(o["half_extents"], f"{at}.half_extents"))
        elif kind == "cylinder":
            m = trimesh.creation.cylinder(
                radius=float(o["radius"]), height=2.0 * float(o["half_length"]), sections=48
            )
        elif kind == "segment":
            m = trimesh.creation.cylinder(radius=0.01, height=2.0 * float(o["half_length"]), sections=12)
            m.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))
        elif kind == "superellipsoid":
            radii = _vec(o["radii"], f"{at}.radii")
            m = _superellipsoid(trimesh, radii, _vec(o["exponents"], f"{at}.exponents", 2))
        elif kind == "smooth_mesh":
            # The Catmull–Clark limit surface's patches as quads, two triangles each.
            quads = np.array(
                [[_vec(p, f"{at}.quads[{k}]") for p in q] for k, q in enumerate(o["quads"])]
            ).reshape(-1, 4, 3)
            faces = np.array([[4 * k, 4 * k + 1, 4 * k + 2, 4 * k, 4 * k + 2, 4 * k + 3] for k in range(len(quads))])
            m = trimesh.Trimesh(vertices=quads.reshape(-1, 3), faces=faces.reshape(-1, 3), process=False)
        elif kind == "mesh":
            pts = np.array([_vec(p, f"{at}.vertices[{k}]") for k, p in enumerate(o["vertices"])])
            m = _convex_hull(trimesh, pts)
            if m is None:
                self.warnings.append(f"object '{name}': its convex hull needs scipy; drawn as points")
                m = pts
        else:
            raise ValueError(f"{at}.type: unknown object type {kind!r}")
        t = np.eye(4)
        t[:3, :3] = _rotation_wxyz(_vec(o["rotation_wxyz"], f"{at}.rotation_wxyz", 4))
        t[:3, 3] = _vec(o["translation"], f"{at}.translation")
        self.solids.append({"name": name, "pose": t, "mesh": m})

    def _trace(self, trace):
        """The iterates of ``trace`` (``postura solve --trace``): per iterate, its
        iteration and phase, each robot's link placements and centre of mass, and the free
        objects' placements by name. Empty when the result has none."""
        if trace is None:
            return []
        if not isinstance(trace, list):
            raise ValueError("trace: expected a list of iterates")
        frames = []
        for k, t in enumerate(trace):
            at = f"trace[{k}]"
            robots = t.get("robots") if isinstance(t, dict) else None
            if not isinstance(robots, list) or len(robots) != len(self.robots):
                raise ValueError(f"{at}.robots: expected {len(self.robots)} robots")
            links, coms = [], []
            for i, (r, entry) in enumerate(zip(self.robots, robots)):
                x, _ = _configuration(r["model"], entry, f"{at}.robots[{i}]", r["fixed_base"])
                poses = r["model"].forward_kinematics(x)
                links.append({link: np.asarray(poses[link]) for link in r["links"]})
                coms.append(np.asarray(r["model"].com(x)))
            objects = {}
            for j, o in enumerate(t.get("objects") or []):
                pose = np.eye(4)
                pose[:3, :3] = _rotation_wxyz(_vec(o["rotation_wxyz"], f"{at}.objects[{j}].rotation_wxyz", 4))
                pose[:3, 3] = _vec(o["translation"], f"{at}.objects[{j}].translation")
                objects[str(o.get("name"))] = pose
            frames.append(
                {
                    "iteration": int(t.get("iteration", k)),
                    "phase": str(t.get("phase", "main")),
                    "links": links,
                    "coms": coms,
                    "objects": objects,
                }
            )
        return frames

    def _support_polygon(self):
        """As ``postura render``: the horizontal convex hull of the points of the contacts
        whose normal points up (within 30°), corners for planar contacts, at the lowest
        such level (within SUPPORT_LEVEL of it), drawn at that height."""
        up = self.up
        pts = []
        for c in self.contacts:
            if c["normal"] is not None and np.dot(c["normal"], up) > math.cos(math.radians(30)):
                pts += [p for p, _ in c["corners"]] if len(c["corners"]) > 1 else [c["point"]]
        if not pts:
            return np.zeros((0, 3))
        h = min(np.dot(p, up) for p in pts)
        pts = [p for p in pts if np.dot(p, up) <= h + SUPPORT_LEVEL]
        e1, e2 = _orthonormal_pair(up)
        hull = _hull_2d([(float(np.dot(p, e1)), float(np.dot(p, e2))) for p in pts])
        return np.array([e1 * a + e2 * b + up * h for a, b in hull]).reshape(-1, 3)

    def _ground_height(self):
        if len(self.support_polygon):
            return float(np.dot(self.support_polygon[0], self.up))
        hs = [float(np.dot(p["origin"], self.up)) for p in self.planes if np.dot(p["normal"], self.up) > 0.9]
        return min(hs) if hs else 0.0

    def camera_position(self):
        """Where the view starts from: a little above the scene, across the widest
        horizontal spread of the contact points (of the link origins with fewer than two
        contacts), on the side of the first robot's front unless an unbounded plane of the
        environment is in the way."""
        lo, hi = self.bounds()
        centre, extent = 0.5 * (lo + hi), max(float(np.linalg.norm(hi - lo)), 0.2)
        up = self.up
        e1, e2 = _orthonormal_pair(up)
        pts = [c["point"] for c in self.contacts]
        if len(pts) < 2:
            pts = list(np.concatenate([r["origins"] for r in self.robots])) if self.robots else []
        flat = np.array([[np.dot(p, e1), np.dot(p, e2)] for p in pts]).reshape(-1, 2)
        if len(flat) >= 2 and np.ptp(flat, axis=0).max() > 1e-6:
            w, v = np.linalg.eigh(np.cov(flat.T))
            side = v[0, 0] * e1 + v[1, 0] * e2  # across the largest spread
        else:
            side = e1
        front = self.robots[0]["front"] if self.robots else e1
        front = _unit(front - up * np.dot(front, up))
        if front is not None and np.dot(side, front) < 0:
            side = -side
        along = np.cross(up, side)
        distance = 1.1 * extent + 0.6
        candidates = [side, -side, along, -along]
        for h in candidates:
            pos = centre + _unit(h + 0.3 * np.cross(up, h) + 0.45 * up) * distance
            walls = [p for p in self.planes if p["half_extents"] is None]
            if all(np.dot(pos - p["origin"], p["normal"]) > 0 for p in walls):
                return pos
        return centre + _unit(side + 0.45 * up) * distance

    def bounds(self):
        """Lower and upper corners of the robots' link origins and the contact points."""
        pts = [r["origins"] for r in self.robots] + [c["point"][None] for c in self.contacts]
        pts = np.concatenate(pts) if pts else np.zeros((1, 3))
        return pts.min(axis=0), pts.max(axis=0)


def _configuration(model, r, at, fixed):
    """The configuration of a robot entry of a result (``base`` and ``joints``) and its
    base quaternion (w, x, y, z)."""
    base = r.get("base") or {}
    if fixed or not base:
        t, q = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    else:
        t = _vec(base["translation"], f"{at}.base.translation")
        q = _vec(base["rotation_wxyz"], f"{at}.base.rotation_wxyz", 4)
    joints = {k: float(v) for k, v in (r.get("joints") or {}).items()}
    balls = {k: _vec(v, f"{at}.ball_joints.{k}", 4) for k, v in (r.get("ball_joints") or {}).items()}
    return model.configuration(translation=t, rotation_wxyz=q, joints=joints, ball_joints=balls), q


def _hull_2d(p):
    """Andrew's monotone chain, counter-clockwise, without repeated or collinear points."""
    p = sorted(set((round(a, 12), round(b, 12)) for a, b in p))
    if len(p) < 3:
        return p

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    for q in reversed(p):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return lower[:-1] + upper[:-1]


def _superellipsoid(trimesh, radii, ex):
    """The superellipsoid of eq. 33 on a latitude-longitude grid (as ``postura render``
    samples it)."""

    def spow(c, e):
        return math.copysign(abs(c) ** e, c)

    rows = []
    for i in range(17):
        eta = math.pi * (i / 16 - 0.5)
        ce, se = spow(math.cos(eta), 2 / ex[1]), spow(math.sin(eta), 2 / ex[1])
        row = []
        for k in range(32):
            w = 2 * math.pi * k / 32
            row.append(
                [
                    radii[0] * ce * spow(math.cos(w), 2 / ex[0]),
                    radii[1] * ce * spow(math.sin(w), 2 / ex[0]),
                    radii[2] * se,
                ]
            )
        rows.append(row)
    v, f = _grid_mesh(np.array(rows))
    return trimesh.Trimesh(vertices=v, faces=f, process=True)


def _cone_mesh(apex, normal, mu, height, around=32):
    """The friction cone |f_t| ≤ μ f_n at ``apex`` about ``normal``, ``height`` long."""
    e1, e2 = _orthonormal_pair(normal)
    rim = [
        apex + normal * height + (e1 * math.cos(a) + e2 * math.sin(a)) * (mu * height)
        for a in np.linspace(0, 2 * math.pi, around, endpoint=False)
    ]
    v = np.array([apex] + rim)
    f = np.array([[0, 1 + k, 1 + (k + 1) % around] for k in range(around)])
    return v, f


# ---------------------------------------------------------------------------------------
# The viser scene


def build_scene(server, result, robots=None, shapes="visual"):
    """Adds the view of ``result`` (see ``load_result``, or a ``Scene``) to a
    ``viser.ViserServer``; returns a dict counting the nodes added by kind (``robot_meshes``, ``force_arrows``,
    ``contact_frames``, ``friction_cones``, ``objects``, ``planes``, ``com``,
    ``support_polygon``) and the ``warnings``."""
    if isinstance(result, Scene):
        scene = result
    else:
        data, result_dir = load_result(result)
        scene = Scene(data, robots=robots, result_dir=result_dir, shapes=shapes)
    data = scene.result
    s = server.scene
    s.set_up_direction(tuple(float(x) for x in scene.up))
    lo, hi = scene.bounds()
    extent = max(float(np.linalg.norm(hi - lo)), 0.2)
    centre = 0.5 * (lo + hi)
    counts = dict.fromkeys(
        [
            "robot_meshes",
            "force_arrows",
            "contact_frames",
            "friction_cones",
            "objects",
            "planes",
            "com",
            "support_polygon",
        ],
        0,
    )

    # What moves along the trace: link meshes, CoM marks, free objects; what belongs to
    # the solution alone (contacts, forces, cones, support polygon) shows at its end only.
    moving = {"links": {}, "com": [], "objects": {}}
    solution_only = []
    for i, r in enumerate(scene.robots):
        root = f"/robot{i}"
        s.add_frame(root, show_axes=False)
        for link, (pose, m) in r["links"].items():
            moving["links"][(i, link)] = s.add_mesh_simple(
                f"{root}/{link}",
                np.asarray(m.vertices),
                np.asarray(m.faces),
                color=ROBOT_COLOR,
                wxyz=_wxyz_of(pose[:3, :3]),
                position=pose[:3, 3],
            )
            counts["robot_meshes"] += 1
        # Centre of mass and its projection on the ground along gravity.
        com = r["com"]
        foot = com - scene.up * (np.dot(com, scene.up) - scene.ground_height)
        moving["com"].append(
            (
                s.add_icosphere(f"/com/{i}", radius=0.025, color=COM_COLOR, position=com),
                s.add_icosphere(f"/com/{i}_ground", radius=0.012, color=COM_COLOR, position=foot),
                s.add_line_segments(
                    f"/com/{i}_drop", np.array([[com, foot]]), colors=COM_COLOR, thickness=0.004
                ),
            )
        )
        counts["com"] += 1

    # Contacts: frames (z along the normal into the robot), forces, friction cones.
    fmax = max([np.linalg.norm(c["force"]) for c in scene.contacts] + [0.0])
    fscale = 0.33 * extent / fmax if fmax > 1e-9 else 0.0
    cone_h = 0.1 * extent
    arrows = []
    for k, c in enumerate(scene.contacts):
        z = c["normal"] if c["normal"] is not None else scene.up
        rot = _rotation_z_to(z)
        frame = s.add_frame(
            f"/contacts/{k}_{c['name']}",
            axes_length=0.06,
            axes_radius=0.004,
            origin_color=FRAME_COLOR,
            wxyz=_wxyz_of(rot),
            position=c["point"],
        )
        solution_only.append(frame)
        counts["contact_frames"] += 1
        if len(c["corners"]) > 1:
            arrows += [(p, p + f * fscale) for p, f in c["corners"]]
        else:
            arrows.append((c["point"], c["point"] + c["force"] * fscale))
        mu = c["friction"]
        if c["normal"] is not None and mu is not None and mu > 0:
            apexes = [p for p, _ in c["corners"]] if len(c["corners"]) > 1 else [c["point"]]
            for j, apex in enumerate(apexes):
                v, f = _cone_mesh(apex, c["normal"], float(mu), cone_h / max(1, len(apexes)) ** 0.5)
                cone = s.add_mesh_simple(
                    f"/cones/{k}_{c['name']}_{j}", v, f, color=CONE_COLOR, opacity=0.35, side="double"
                )
                solution_only.append(cone)
                counts["friction_cones"] += 1
    arrows = [(a, b) for a, b in arrows if np.linalg.norm(b - a) > 1e-6]
    if arrows:
        forces = s.add_arrows(
            "/forces",
            np.array(arrows),
            colors=FORCE_COLOR,
            shaft_radius=0.006,
            head_radius=0.015,
            head_length=0.03,
        )
        solution_only.append(forces)
        counts["force_arrows"] = len(arrows)

    # Support polygon, at ground level.
    sp = scene.support_polygon
    if len(sp) >= 2:
        loop = np.array([[sp[j], sp[(j + 1) % len(sp)]] for j in range(len(sp))])
        outline = s.add_line_segments(
            "/support_polygon/outline", loop + scene.up * 0.002, colors=SUPPORT_COLOR, thickness=0.008
        )
        solution_only.append(outline)
        if len(sp) >= 3:
            faces = np.array([[0, j, j + 1] for j in range(1, len(sp) - 1)])
            area = s.add_mesh_simple(
                "/support_polygon/area",
                sp + scene.up * 0.001,
                faces,
                color=SUPPORT_COLOR,
                opacity=0.3,
                side="double",
            )
            solution_only.append(area)
        counts["support_polygon"] = 1

    # Environment.
    for k, p in enumerate(scene.planes):
        u, w = p["axes"]
        if p["half_extents"] is not None:
            a, b = p["half_extents"]
            o = p["origin"]
        else:
            a = b = max(1.0, 0.8 * extent)
            # An unbounded plane: a square about the scene's centre projected on it.
            o = centre - p["normal"] * np.dot(centre - p["origin"], p["normal"])
        v = np.array([o + sa * a * u + sb * b * w for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        s.add_mesh_simple(
            f"/environment/{k}_{p['name']}",
            v,
            np.array([[0, 1, 2], [0, 2, 3]]),
            color=PLANE_COLOR,
            opacity=0.6,
            side="double",
        )
        counts["planes"] += 1
    for k, o in enumerate(scene.solids):
        name = f"/environment/{len(scene.planes) + k}_{o['name']}"
        pose, m = o["pose"], o["mesh"]
        if isinstance(m, np.ndarray):
            handle = s.add_point_cloud(
                name,
                m,
                colors=OBJECT_COLOR,
                point_size=0.01,
                wxyz=_wxyz_of(pose[:3, :3]),
                position=pose[:3, 3],
            )
        else:
            handle = s.add_mesh_simple(
                name,
                np.asarray(m.vertices),
                np.asarray(m.faces),
                color=OBJECT_COLOR,
                opacity=0.8,
                wxyz=_wxyz_of(pose[:3, :3]),
                position=pose[:3, 3],
            )
        moving["objects"][o["name"]] = handle
        counts["objects"] += 1

    server.initial_camera.look_at = centre
    server.initial_camera.position = scene.camera_position()

    # What the result is.
    status = data.get("status", "?")
    lines = [f"**{status}**"]
    if data.get("iterations") is not None:
        lines.append(f"{data['iterations']} iterations")
    verified = (data.get("verification") or {}).get("verified")
    if verified is not None:
        lines.append("verified" if verified else "does not verify")
    if fscale > 0:
        lines.append(f"forces: 1 m = {1.0 / fscale:.0f} N")
    server.gui.add_markdown(", ".join(lines))
    for w in scene.warnings:
        server.gui.add_markdown(f"_{w}_")
    counts["warnings"] = list(scene.warnings)
    counts["iterates"] = len(scene.trace)
    counts["iterate_slider"] = _iterate_slider(server, scene, moving, solution_only)
    return counts


def _iterate_slider(server, scene, moving, solution_only):
    """A slider over the iterates of the result's trace (none without one): it poses the
    robots, their CoM marks and the free objects at the chosen iterate, and shows the
    contacts, forces, cones and support polygon at the last one only (they are the
    solution's). Returns the slider's handle, or None."""
    trace = scene.trace
    if len(trace) < 2:
        return None
    last = len(trace) - 1
    slider = server.gui.add_slider("iterate", min=0, max=last, step=1, initial_value=last)
    label = server.gui.add_markdown("")

    def show(k):
        frame = trace[k]
        for (i, link), h in moving["links"].items():
            pose = frame["links"][i][link]
            h.wxyz, h.position = _wxyz_of(pose[:3, :3]), pose[:3, 3]
        for i, (ball, ground, drop) in enumerate(moving["com"]):
            com = frame["coms"][i]
            foot = com - scene.up * (np.dot(com, scene.up) - scene.ground_height)
            ball.position, ground.position = com, foot
            drop.points = np.array([[com, foot]])
        for name, pose in frame["objects"].items():
            h = moving["objects"].get(name)
            if h is not None:
                h.wxyz, h.position = _wxyz_of(pose[:3, :3]), pose[:3, 3]
        for h in solution_only:
            h.visible = k == last
        label.content = f"iterate {k} of {last}: iteration {frame['iteration']} ({frame['phase']})"

    slider.on_update(lambda _: show(int(slider.value)))
    show(last)
    return slider


def view(result, port=8080, host="127.0.0.1", robots=None, shapes="visual", block=True):
    """Starts a viser server showing ``result`` (a ``postura.Solution``, a dict of the
    result JSON, or the path of a result JSON) at http://HOST:PORT. ``robots``: the folder
    relative robot paths are looked up in (as ``--robots``); ``shapes``: ``"visual"`` (the
    robot file's visual geometry) or ``"capsules"`` (the collision capsules the solver
    keeps apart). With ``block`` (default) it serves until interrupted; otherwise it
    returns the server (``server.stop()`` ends it)."""
    viser = _need("viser", "viser")
    # The result is read before the server starts, so that a bad one starts nothing.
    data, result_dir = load_result(result)
    scene = Scene(data, robots=robots, result_dir=result_dir, shapes=shapes)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    try:
        build_scene(server, scene)
    except BaseException:
        server.stop()
        raise
    if not block:
        return server
    print(f"postura view: http://{host}:{server.get_port()} (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return None


def main(argv=None):
    """``python -m postura.view RESULT.json [--port P] [--host H] [--robots DIR]``."""
    ap = argparse.ArgumentParser(
        prog="python -m postura.view",
        description="Shows a posture result (postura solve --out) in the browser.",
    )
    ap.add_argument("result", help="result JSON written by `postura solve --out`")
    ap.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    ap.add_argument(
        "--robots",
        help="folder for relative robot paths (default $POSTURA_ROBOTS, else $POSTURA_SHARED/robots)",
    )
    ap.add_argument(
        "--capsules",
        action="store_true",
        help="draw the collision capsules instead of the visual geometry",
    )
    a = ap.parse_args(argv)
    try:
        shapes = "capsules" if a.capsules else "visual"
        view(a.result, port=a.port, host=a.host, robots=a.robots, shapes=shapes)
    except (OSError, ValueError, KeyError, ImportError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


class _CallableModule(types.ModuleType):
    """``postura.view`` is both this module and the function ``view``: importing the
    module replaces the package's attribute, which then still calls ``view``."""

    def __call__(self, *args, **kwargs):
        return view(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule

if __name__ == "__main__":
    sys.exit(main())
