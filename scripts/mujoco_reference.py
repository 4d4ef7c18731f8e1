"""MuJoCo reference values for the MJCF reader's test (crates/postura-robot/tests/mujoco.rs).

Usage: python mujoco_reference.py OUT.json [MODEL.xml ...]

Besides the models given, it adds the MJCF humanoids shipped in the installed PyPI
packages (gymnasium's humanoid, dm_control's suite humanoid and CMU humanoid) when they
are installed. For every model it writes the static body data (mass, centre of mass,
inertia in the body frame) and, for a few seeded random configurations, the body
placements (`mj_kinematics`), the centre of mass and the gravity torques (`qfrc_bias`
at zero velocity).
"""

import importlib.util
import json
import os
import sys

import mujoco
import numpy as np


def packaged_models():
    """The humanoid MJCF files inside installed packages (those that are installed)."""
    out = []
    for pkg, rel in [
        ("gymnasium", "envs/mujoco/assets/humanoid.xml"),
        ("dm_control", "suite/humanoid.xml"),
        ("dm_control", "suite/humanoid_CMU.xml"),
    ]:
        # Located without importing (dm_control is installed without its dependencies).
        spec = importlib.util.find_spec(pkg)
        for base in (spec.submodule_search_locations or []) if spec else []:
            if os.path.isfile(os.path.join(base, rel)):
                out.append(os.path.join(base, rel))
                break
    return out


def model_reference(path, rng, n_configs=4):
    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(m.nbody)]
    bodies = []
    for b in range(1, m.nbody):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, m.body_iquat[b])
        rot = rot.reshape(3, 3)
        inertia = rot @ np.diag(m.body_inertia[b]) @ rot.T
        bodies.append(
            {
                "name": names[b],
                "mass": float(m.body_mass[b]),
                "com": m.body_ipos[b].tolist(),
                "inertia": inertia.reshape(-1).tolist(),
            }
        )
    joints = []
    for j in range(m.njnt):
        joints.append(
            {
                "name": mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j),
                "type": int(m.jnt_type[j]),
                "qposadr": int(m.jnt_qposadr[j]),
                "dofadr": int(m.jnt_dofadr[j]),
                "qpos0": float(m.qpos0[m.jnt_qposadr[j]]),
            }
        )
    configs = []
    for k in range(n_configs):
        q = m.qpos0.copy()
        for j in range(m.njnt):
            a = m.jnt_qposadr[j]
            t = m.jnt_type[j]
            if t == mujoco.mjtJoint.mjJNT_FREE:
                q[a : a + 3] = rng.uniform(-1, 1, 3) if k > 0 else q[a : a + 3]
                quat = rng.normal(size=4) if k > 0 else q[a + 3 : a + 7]
                q[a + 3 : a + 7] = quat / np.linalg.norm(quat)
            elif t == mujoco.mjtJoint.mjJNT_BALL:
                quat = rng.normal(size=4) if k > 0 else q[a : a + 4]
                q[a : a + 4] = quat / np.linalg.norm(quat)
            elif t in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                lo, hi = (m.jnt_range[j] if m.jnt_limited[j] else (-np.pi, np.pi))
                q[a] = rng.uniform(lo, hi) if k > 0 else q[a]
        d.qpos[:] = q
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        configs.append(
            {
                "qpos": q.tolist(),
                "xpos": d.xpos[1:].reshape(-1).tolist(),
                "xmat": d.xmat[1:].reshape(-1).tolist(),
                "com": d.subtree_com[0].tolist(),
                "qfrc_bias": d.qfrc_bias.tolist(),
            }
        )
    return {
        "file": os.path.abspath(path),
        "gravity": m.opt.gravity.tolist(),
        "bodies": bodies,
        "joints": joints,
        "configs": configs,
    }


def main():
    out = sys.argv[1]
    paths = sys.argv[2:] + packaged_models()
    rng = np.random.default_rng(7)
    models = [model_reference(p, rng) for p in paths]
    with open(out, "w") as f:
        json.dump({"mujoco": mujoco.__version__, "models": models}, f)
    print(f"{len(models)} models written to {out}")


if __name__ == "__main__":
    main()
