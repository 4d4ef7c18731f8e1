"""Robot kinematics and statics against Pinocchio on Talos; Pinocchio's configuration."""

import numpy as np
import pytest

import postura


@pytest.fixture(scope="module")
def talos(talos_urdf, talos_srdf):
    return postura.Robot.from_urdf(talos_urdf, srdf=talos_srdf)


@pytest.fixture(scope="module")
def pin_talos(pin, talos_urdf):
    model = pin.buildModelFromUrdf(str(talos_urdf), pin.JointModelFreeFlyer())
    return model, model.createData()


def random_qs(robot, count, seed):
    """Random configurations: base anywhere near the origin, joints inside their limits."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.lower, robot.upper
    out = []
    for _ in range(count):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        joints = lo + (hi - lo) * rng.uniform(size=lo.size)
        out.append(np.concatenate([rng.uniform(-1, 1, 3), quat, joints]))
    return out


def test_robot_basics(talos):
    assert talos.free_flyer and talos.nq == 7 + len(talos.joint_names) and talos.nv == 6 + len(talos.joint_names)
    assert len(talos.joint_names) == 32
    assert abs(talos.mass - 90.0) < 5.0
    lims = talos.joint_limits
    name = talos.joint_names[0]
    assert lims[name][0] == talos.lower[0] and lims[name][1] == talos.upper[0]
    assert np.all(talos.effort > 0)
    q = talos.reference_posture("half_sitting")
    assert q.shape == (talos.nq,)
    q2 = talos.configuration(translation=q[:3], rotation_wxyz=q[3:7], joints=dict(zip(talos.joint_names, q[7:])))
    np.testing.assert_allclose(q2, q, atol=1e-14)


def test_joint_order_is_pinocchios(talos, pin_talos):
    model, _ = pin_talos
    assert talos.pinocchio_joint_names == list(model.names)[2:]
    assert model.nq == talos.nq


def test_forward_kinematics_and_com_match_pinocchio(pin, talos, pin_talos):
    model, data = pin_talos
    for q in random_qs(talos, 6, seed=1):
        qp = talos.to_pinocchio_q(q)
        pin.framesForwardKinematics(model, data, qp)
        fk = talos.forward_kinematics(q)
        assert len(fk) == len(talos.link_names)
        for link, m in fk.items():
            assert m.shape == (4, 4)
            fid = model.getFrameId(link, pin.BODY)
            assert fid < model.nframes, link
            np.testing.assert_allclose(m, data.oMf[fid].homogeneous, atol=1e-10, rtol=0, err_msg=link)
        np.testing.assert_allclose(talos.com(q), pin.centerOfMass(model, data, qp), atol=1e-10, rtol=0)


def test_static_torques_match_pinocchio(pin, talos, pin_talos):
    model, data = pin_talos
    rng = np.random.default_rng(7)
    links = ["left_sole_link", "right_sole_link", "gripper_left_base_link"]
    names = list(model.names)
    for q in random_qs(talos, 6, seed=2):
        qp = talos.to_pinocchio_q(q)
        fk = talos.forward_kinematics(q)
        wrenches = []
        for link in links:
            p = fk[link][:3, 3] + rng.uniform(-0.1, 0.1, 3)
            wrenches.append({
                "link": link,
                "point_world": p,
                "force_world": rng.uniform(-300, 300, 3),
                "torque_world": rng.uniform(-20, 20, 3),
            })
        tau, base = talos.static_torques(q, wrenches, base=True)
        assert tau.shape == (len(talos.joint_names),) and base.shape == (6,)
        # Pinocchio: tau = g(q) - sum_k J_k^T w_k, with each wrench about its link's origin
        # in world-aligned axes.
        ref = pin.computeGeneralizedGravity(model, data, qp).copy()
        pin.computeJointJacobians(model, data, qp)
        pin.updateFramePlacements(model, data)
        for w in wrenches:
            fid = model.getFrameId(w["link"], pin.BODY)
            origin = data.oMf[fid].translation
            jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            f = np.asarray(w["force_world"])
            couple = np.cross(np.asarray(w["point_world"]) - origin, f) + w["torque_world"]
            ref -= jac.T @ np.concatenate([f, couple])
        for j, name in enumerate(talos.joint_names):
            k = model.joints[names.index(name)].idx_v
            assert abs(tau[j] - ref[k]) <= 1e-10 * max(1.0, abs(ref[k])), name
        # Without wrenches: gravity alone.
        tau0 = talos.static_torques(q)
        g = pin.computeGeneralizedGravity(model, data, qp)
        for j, name in enumerate(talos.joint_names):
            k = model.joints[names.index(name)].idx_v
            assert abs(tau0[j] - g[k]) <= 1e-10 * max(1.0, abs(g[k])), name


def test_pinocchio_q_round_trips(talos):
    for q in random_qs(talos, 5, seed=3):
        qp = talos.to_pinocchio_q(q)
        np.testing.assert_allclose(qp[3:7], [q[4], q[5], q[6], q[3]], atol=1e-15)
        back = talos.from_pinocchio_q(qp)
        np.testing.assert_allclose(back, q, atol=1e-14, rtol=0)
    names = list(reversed(talos.joint_names))
    q = random_qs(talos, 1, seed=4)[0]
    qp = talos.to_pinocchio_q(q, joint_names=names)
    np.testing.assert_allclose(qp[7:], q[7:][::-1], atol=0)
    np.testing.assert_allclose(talos.from_pinocchio_q(qp, joint_names=names), q, atol=1e-14)


def test_solution_feeds_pinocchio(pin, repo, shared, talos, pin_talos):
    model, data = pin_talos
    s = postura.Scenario.from_file(repo / "examples/talos_four_contacts.toml", robots=shared / "robots")
    sol = postura.solve(s)
    assert sol.converged
    qp = sol.to_pinocchio_q(talos)
    np.testing.assert_allclose(qp, talos.to_pinocchio_q(sol.q), atol=0)
    pin.framesForwardKinematics(model, data, qp)
    for c in sol.contacts:
        if c["name"].endswith("gripper"):
            fid = model.getFrameId(c["link"], pin.BODY)
            np.testing.assert_allclose(data.oMf[fid].translation, c["point_world"], atol=1e-9)


def test_builtin_humanoid_statics_balance():
    """At the default scenario's solution the contact wrenches balance gravity (eq. 6)."""
    sol = postura.solve(postura.Scenario())
    r = postura.Robot.builtin_humanoid()
    ws = [{"link": c["link"], "point_world": c["point_world"], "force_world": c["force_world"],
           "torque_world": c["torque_world"]} for c in sol.contacts]
    tau, base = r.static_torques(sol.q, ws, base=True)
    assert np.max(np.abs(base)) < 1e-6 * r.mass * 9.81
    assert np.all(np.abs(tau) <= r.effort + 1e-6)


def _axis_angle(axis, a):
    """Rotation matrix about a unit axis."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k


def _quat_wxyz(r):
    """A unit quaternion (w, x, y, z) of a rotation matrix with w > 0 (small rotations)."""
    w = 0.5 * np.sqrt(1.0 + np.trace(r))
    return np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w),
                     (r[1, 0] - r[0, 1]) / (4 * w)])


def test_ball_joints_are_quaternions_in_q_and_move_a_leg_like_three_hinges(repo):
    """The MJCF humanoid with ball hips against the same robot with three hip hinges."""
    balls = postura.Robot.from_urdf(repo / "examples/robots/mjcf_ball_humanoid.xml")
    hinges = postura.Robot.from_urdf(repo / "examples/robots/mjcf_humanoid.xml")
    assert balls.ball_joint_names == ["left_hip", "right_hip", "left_shoulder", "right_shoulder"]
    assert len(balls.neutral()) == 7 + len(balls.joint_names) + 4 * 4
    a, b, c = 0.3, -0.2, -0.5
    rot = _axis_angle([1, 0, 0], a) @ _axis_angle([0, 0, 1], b) @ _axis_angle([0, 1, 0], c)
    qb = balls.configuration(joints={"left_knee": 0.7},
                             ball_joints={"left_hip": list(_quat_wxyz(rot))})
    qh = hinges.configuration(joints={"left_knee": 0.7, "left_hip_x": a, "left_hip_z": b,
                                      "left_hip_y": c})
    fb, fh = balls.forward_kinematics(qb), hinges.forward_kinematics(qh)
    for link in ["left_thigh", "left_shin", "left_sole"]:
        np.testing.assert_allclose(fb[link], fh[link], atol=1e-12)
    # Gravity torques: the ball's three (child-frame axes) give the hip moment that the
    # three hinge torques give along their axes.
    tb, tbase = balls.static_torques(qb, base=True)
    th, thbase = hinges.static_torques(qh, base=True)
    np.testing.assert_allclose(tbase, thbase, atol=1e-9)
    k = len(balls.joint_names)
    moment = fb["left_thigh"][:3, :3] @ tb[k:k + 3]
    names = hinges.joint_names
    axes = []
    for axis, n in [([1, 0, 0], "left_hip_x"), ([0, 0, 1], "left_hip_z"), ([0, 1, 0], "left_hip_y")]:
        parent = fh["pelvis"][:3, :3]
        if n == "left_hip_x":
            r = parent
        elif n == "left_hip_z":
            r = parent @ _axis_angle([1, 0, 0], a)
        else:
            r = parent @ _axis_angle([1, 0, 0], a) @ _axis_angle([0, 0, 1], b)
        axes.append(r @ np.array(axis, float))
    tau = [th[names.index(n)] for n in ["left_hip_x", "left_hip_z", "left_hip_y"]]
    np.testing.assert_allclose(moment, np.linalg.solve(np.array(axes), tau), atol=1e-9)
    with pytest.raises(postura.Error, match="ball joints"):
        balls.to_pinocchio_q(qb)
    with pytest.raises(postura.Error, match="ball_joints\\['left_hip'\\]"):
        balls.configuration(ball_joints={"left_hip": [0, 0, 0, 0]})


def test_a_ball_joint_posture_solves_and_balances(repo):
    """The ball-joint example through Python: its quaternions, and statics recomputed."""
    s = postura.Scenario.from_file(repo / "examples/mjcf_ball_humanoid_reach.toml")
    sol = postura.solve(s)
    assert sol.converged and sol.verification["verified"]
    r = postura.Robot.from_urdf(repo / "examples/robots/mjcf_ball_humanoid.xml")
    robot = sol.robots[0]
    assert sorted(robot["ball_joints"]) == sorted(r.ball_joint_names)
    assert len(sol.q) == 7 + len(r.joint_names) + 16
    for i, name in enumerate(r.ball_joint_names):
        w = sol.q[7 + len(r.joint_names) + 4 * i:][:4]
        np.testing.assert_allclose(w, robot["ball_joints"][name])
    ws = [{"link": c["link"], "point_world": c["point_world"], "force_world": c["force_world"],
           "torque_world": c["torque_world"]} for c in sol.contacts]
    tau, base = r.static_torques(sol.q, ws, base=True)
    assert np.max(np.abs(base)) < 1e-6 * r.mass * 9.81
    assert len(tau) == len(r.joint_names) + 12
