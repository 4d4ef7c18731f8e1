"""The Ray example runs on 2 local workers with 20 problems and gives the local results."""

import json
import subprocess
import sys

import pytest

import postura
from conftest import _need, humanoid_variants


def test_ray_batch_on_two_local_workers(repo, tmp_path):
    try:
        import ray  # noqa: F401
    except ImportError:
        _need("ray is not installed")
    out = tmp_path / "ray.json"
    run = subprocess.run(
        [sys.executable, str(repo / "examples/python/ray_batch.py"), "--workers", "2", "--problems", "20",
         "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "20 problems on 2 CPUs" in run.stdout and "problems/s" in run.stdout
    results = json.loads(out.read_text())
    assert len(results) == 20
    local = [postura.solve(s).to_dict() for s in humanoid_variants(20)]
    for r, l in zip(results, local):
        assert r["status"] == l["status"] == "converged"
        assert r["iterations"] == l["iterations"]
        # Another process: the same iterates up to rounding (1e-15 seen), not bitwise.
        for name, v in l["robots"][0]["joints"].items():
            assert abs(r["robots"][0]["joints"][name] - v) <= 1e-12, name
