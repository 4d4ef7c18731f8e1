"""Bad input raises postura.Error (a ValueError) with a message naming it."""

import math

import pytest

import postura


def test_error_is_a_value_error():
    assert issubclass(postura.Error, ValueError)


def test_unknown_key_names_the_key_and_line():
    text = postura.DEFAULT_SCENARIO_TOML.replace('sole = [0.1, 0.05]', 'sole = [0.1, 0.05]\nfoo = 1', 1)
    s = postura.Scenario.from_toml(text, name="bad.toml")
    with pytest.raises(postura.Error, match=r"bad\.toml:\d+: .*unknown field `foo`"):
        postura.solve(s)


def test_unknown_key_in_a_dict_edit():
    s = postura.Scenario()
    s.add_contact(name="extra", link="left_hand", type="point", surface="wall", grip=1.0)
    with pytest.raises(postura.Error, match="unknown field `grip`"):
        s.validate()


def test_missing_file_names_the_file(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(postura.Error, match="nope.toml"):
        postura.Scenario.from_file(missing)
    with pytest.raises(postura.Error, match="nope.urdf"):
        postura.Robot.from_urdf(tmp_path / "nope.urdf")
    s = postura.Scenario()
    s["robot"] = [dict(s["robot"][0], urdf="robots/nope.urdf")]
    with pytest.raises(postura.Error, match=r"robot\[0\] 'humanoid'\.urdf: file not found: .*nope\.urdf"):
        postura.solve(s)


def test_nan_target_names_the_field():
    s = postura.Scenario()
    s.add_task(type="position", link="head", target=[0.0, math.nan, 1.2])
    with pytest.raises(postura.Error, match=r"task\[0\]\.target\[1\]: must be a number, got NaN"):
        postura.solve(s)


def test_bad_values_from_python():
    s = postura.Scenario()
    with pytest.raises(postura.Error, match=r"contact\[3\]\.friction: None"):
        s.add_contact(name="x", link="head", type="point", friction=None)
    with pytest.raises(postura.Error, match="no entry named 'nobody'"):
        s.set_contact("nobody", friction=0.3)
    with pytest.raises(postura.Error, match=r"scenarios\[1\]: .*unknown field `grip`"):
        bad = postura.Scenario()
        bad.set_contact("right_hand", grip=1)
        postura.solve_many([postura.Scenario(), bad])
    with pytest.raises(postura.Error, match="settings|solver"):
        postura.solve(postura.Scenario(), settings={"hessian_update": "newton"})


def test_bad_configurations():
    r = postura.Robot.builtin_humanoid()
    with pytest.raises(postura.Error, match=r"q: expected \d+ numbers"):
        r.forward_kinematics([0.0, 1.0])
    q = r.neutral()
    q[9] = math.nan
    with pytest.raises(postura.Error, match=r"q\[9\]: must be finite"):
        r.com(q)
    with pytest.raises(postura.Error, match="unknown key 'force'"):
        r.static_torques(r.neutral(), [{"link": "left_sole", "point_world": [0, 0, 0], "force": [0, 0, 1]}])
    with pytest.raises(postura.Error, match="nolink"):
        r.static_torques(r.neutral(), [{"link": "nolink", "point_world": [0, 0, 0], "force_world": [0, 0, 1]}])
