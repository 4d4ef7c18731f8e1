"""Solving from Python: the same results as the command line, batches, edits."""

import json
import math
import subprocess

import numpy as np
import pytest

import postura
from conftest import humanoid_variants


def _strip_time(d):
    d = dict(d)
    d.pop("solve_time_s")
    return d


def _assert_same_result(a, b, tol=1e-12):
    """Two result dicts: same status, iterations and keys; numbers within tol."""
    assert a["status"] == b["status"]
    assert a["iterations"] == b["iterations"]
    assert a["failed_attempts"] == b["failed_attempts"]
    assert set(a) == set(b)

    def close(x, y, path):
        if isinstance(x, dict):
            assert set(x) == set(y), path
            for k in x:
                close(x[k], y[k], f"{path}.{k}")
        elif isinstance(x, list):
            assert len(x) == len(y), path
            for i, (u, v) in enumerate(zip(x, y)):
                close(u, v, f"{path}[{i}]")
        elif isinstance(x, float) or isinstance(y, float):
            assert abs(x - y) <= tol * max(1.0, abs(x)), f"{path}: {x} != {y}"
        else:
            assert x == y, path

    close(_strip_time(a), _strip_time(b), "result")


def test_default_scenario_matches_cli(tmp_path, postura_bin):
    out = tmp_path / "cli.json"
    subprocess.run([postura_bin, "solve", "--out", str(out)], check=True, capture_output=True)
    cli = json.loads(out.read_text())
    sol = postura.solve(postura.Scenario())
    assert sol.converged and sol.status == "converged" == cli["status"]
    py = json.loads(sol.to_json())
    _assert_same_result(py, cli)
    # The fields of the object agree with its JSON.
    assert sol.iterations == cli["iterations"]
    joints = cli["robots"][0]["joints"]
    assert list(sol.joints) == list(sol.joint_names) and set(joints) == set(sol.joints)
    for name, v in joints.items():
        assert abs(sol.joints[name] - v) <= 1e-12
    q = sol.q
    assert isinstance(q, np.ndarray) and q.shape == (7 + len(joints),)
    base = cli["robots"][0]["base"]
    np.testing.assert_allclose(q[:3], base["translation"], atol=1e-12, rtol=0)
    np.testing.assert_allclose(q[3:7], base["rotation_wxyz"], atol=1e-12, rtol=0)
    np.testing.assert_allclose(sol.base["translation"], base["translation"], atol=1e-12, rtol=0)
    for c in cli["contacts"]:
        np.testing.assert_allclose(sol.contact_forces[c["name"]], c["force_world"], atol=1e-9, rtol=0)
    assert sol.solve_time > 0 and math.isfinite(sol.max_constraint_violation)
    v = sol.verification
    assert v is None or v == py["verification"]


def test_dict_round_trip_gives_the_same_solution():
    a = postura.solve(postura.Scenario())
    s = postura.Scenario(postura.Scenario().to_dict())
    b = postura.solve(s)
    _assert_same_result(a.to_dict(), b.to_dict(), tol=0.0)
    t = postura.Scenario.from_toml(postura.Scenario().to_toml())
    _assert_same_result(a.to_dict(), postura.solve(t).to_dict(), tol=0.0)


def test_editing_a_scenario_changes_its_solution():
    s = postura.Scenario()
    s.add_task(type="com", lower=[-0.02, -0.05, -math.inf], upper=[0.02, 0.05, math.inf])
    s.set_solver(max_iterations=200)
    sol = postura.solve(s)
    assert sol.converged
    com_task = s["task"][0]
    assert com_task["type"] == "com" and s["solver"]["max_iterations"] == 200
    s.set_task_target(0, [0.0, -0.05, 0.8])
    assert s["task"][0]["lower"] == [0.0, -0.05, 0.8]
    s2 = postura.Scenario()
    s2.set_contact("right_hand", friction=0.5)
    assert [c["friction"] for c in s2["contact"] if c["name"] == "right_hand"] == [0.5]
    s2.remove_contact("right_hand")
    assert [c["name"] for c in s2["contact"]] == ["left_foot", "right_foot"]
    assert postura.solve(s2).converged


def test_settings_override_the_scenario():
    sol = postura.solve(postura.Scenario(), settings={"max_iterations": 3, "fallback": []})
    assert not sol.converged and sol.iterations <= 3
    assert sol.status != "converged" and sol.message


def test_solve_many_equals_single_solves():
    problems = humanoid_variants(20)
    batch = postura.solve_many(problems, threads=2)
    assert len(batch) == 20
    singles = [postura.solve(s) for s in humanoid_variants(20)]
    walls = set()
    for b, s in zip(batch, singles):
        _assert_same_result(b.to_dict(), s.to_dict(), tol=0.0)
        walls.add(round(b.contacts[2]["point_world"][1], 6))
    assert len(walls) == 20, "the 20 problems differ"
    # Default thread count, and scenarios solved before (parsed once, reused).
    again = postura.solve_many(problems)
    for b, a in zip(batch, again):
        _assert_same_result(b.to_dict(), a.to_dict(), tol=0.0)


def test_scenarios_pickle():
    import pickle

    s = humanoid_variants(3)[1]
    t = pickle.loads(pickle.dumps(s))
    assert t.to_dict() == s.to_dict()
    _assert_same_result(postura.solve(s).to_dict(), postura.solve(t).to_dict(), tol=0.0)


def test_talos_four_contacts(repo, shared):
    s = postura.Scenario.from_file(repo / "examples/talos_four_contacts.toml", robots=shared / "robots")
    s.set_contact("left_gripper", position=[0.32, 0.4, 0.92])
    sol = postura.solve(s)
    assert sol.converged
    grip = [c for c in sol.contacts if c["name"] == "left_gripper"][0]
    np.testing.assert_allclose(grip["point_world"], [0.32, 0.4, 0.92], atol=1e-6)


def test_a_carried_box_is_in_the_result(repo):
    sol = postura.solve(postura.Scenario(str(repo / "examples" / "humanoid_carry_box.toml")))
    assert sol.converged and sol.verification["verified"]
    (box,) = sol.objects
    assert box["name"] == "box"
    assert np.linalg.norm(box["translation"] - [0.35, 0.0, 0.85]) < 0.02
    assert abs(np.linalg.norm(box["rotation_wxyz"]) - 1.0) < 1e-12
    # The hands' forces on the robot are the box's reactions: with its weight they cancel.
    hands = [c for c in sol.contacts if c["name"].endswith("hand")]
    total = sum(c["force_world"] for c in hands)
    assert np.allclose(total, [0.0, 0.0, -2.0 * 9.81], atol=1e-6)
    assert sol.to_dict()["objects"][0]["name"] == "box"
