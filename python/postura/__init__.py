"""Postura: multi-contact postures of robots by constrained optimization on manifolds.

The core is Rust (the ``postura-posture`` and ``postura-robot`` crates); this package is
its PyO3 binding. See docs/python.md in the repository.

>>> import postura
>>> sol = postura.solve(postura.Scenario())   # the built-in humanoid against a wall
>>> sol.converged
True
"""

from ._postura import (  # noqa: F401
    DEFAULT_SCENARIO_TOML,
    Error,
    Robot,
    Scenario,
    Solution,
    __version__,
    read_mesh,
    solve,
    solve_many,
)

__all__ = [
    "DEFAULT_SCENARIO_TOML",
    "Error",
    "Robot",
    "Scenario",
    "Solution",
    "solve",
    "solve_many",
    "read_mesh",
    "view",
    "__version__",
]


def view(result, port=8080, host="127.0.0.1", robots=None, shapes="visual", block=True):
    """Shows a posture result in the browser (the extra ``postura[viewer]``: viser and
    trimesh): ``result`` is a ``postura.Solution``, a dict of the result JSON or the path
    of a result JSON; see ``postura.view.view`` and docs/python.md, "Viewer"."""
    from .view import view as _view

    return _view(result, port=port, host=host, robots=robots, shapes=shapes, block=block)
