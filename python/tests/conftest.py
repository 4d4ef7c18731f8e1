"""Shared fixtures of the Python tests: the repository, the shared data and the CLI."""

import os
import pathlib
import shutil

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


def _need(what):
    """Skip with a notice, but fail under CI, where everything must be there."""
    if os.environ.get("CI"):
        pytest.fail(f"{what} (required when CI is set)")
    pytest.skip(what)


@pytest.fixture(scope="session")
def repo():
    return REPO


@pytest.fixture(scope="session")
def shared():
    """The shared data folder: $POSTURA_SHARED, else ../shared next to the repository."""
    d = pathlib.Path(os.environ.get("POSTURA_SHARED", REPO.parent / "shared"))
    if not (d / "robots").is_dir():
        _need(f"shared data not found at {d} (set POSTURA_SHARED)")
    return d


@pytest.fixture(scope="session")
def talos_urdf(shared):
    return shared / "robots/talos_data/robots/talos_reduced.urdf"


@pytest.fixture(scope="session")
def talos_srdf(shared):
    return shared / "robots/talos_data/srdf/talos.srdf"


@pytest.fixture(scope="session")
def postura_bin():
    """The `postura` command: $POSTURA_BIN, else target/{debug,release}/postura, else PATH."""
    candidates = [os.environ.get("POSTURA_BIN")]
    candidates += [str(REPO / "target" / p / "postura") for p in ("debug", "release")]
    candidates += [shutil.which("postura")]
    for c in candidates:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    _need("the postura command was not found (cargo build -p postura, or set POSTURA_BIN)")


@pytest.fixture(scope="session")
def pin():
    try:
        import pinocchio
    except ImportError:
        _need("pinocchio (PyPI package `pin`) is not installed")
    return pinocchio


def humanoid_variants(n):
    """`n` variants of the default scenario: the wall at different distances."""
    import postura

    out = []
    for i in range(n):
        s = postura.Scenario()
        s.set_object("wall", point=[0.0, -0.42 - 0.06 * i / max(n - 1, 1), 0.0])
        out.append(s)
    return out
