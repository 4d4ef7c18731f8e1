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
    "__version__",
]
