"""Experts for the environments, by name, without ``mcdpr_gym`` depending on ``planners``.

An expert is any object with ``reset(scenario, preset, config, seed, backend)`` (called at every
env reset, it may plan; ``backend`` is "bullet" or "kinematic") and ``act(t, state) -> action``
(``t`` [s] since reset, ``state`` the backend's state dict; the action in the env's action
space). ``planners.expert`` registers one expert per planner name of ``mcdpr plan
--list-planners`` when it is imported; :func:`make_expert` imports it on first use, so
``gym.make(ID, expert="adaptive-rrt")`` just works when the ``planners`` package is installed,
and the arrows still point one way at module level.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

EXPERT_PROVIDERS = ("planners.expert",)  # modules that register experts when imported


class Expert(Protocol):
    def reset(self, scenario: Any, preset: Any, config: Any, seed: int,
              backend: str = "bullet") -> None: ...

    def act(self, t: float, state: dict[str, Any]) -> np.ndarray: ...


EXPERTS: dict[str, Callable[..., Expert]] = {}


def register_expert(name: str, factory: Callable[..., Expert]) -> None:
    """Make ``factory(**options)`` available as expert ``name`` (re-registering replaces it)."""
    EXPERTS[name] = factory


def make_expert(name: str, **options: Any) -> Expert:
    """The expert ``name``, built with ``options``; ``ValueError`` for an unknown name. A
    provider that is not installed registers nothing; an ``ImportError`` inside one that is
    (a dependency it lacks) is raised as it is."""
    if name not in EXPERTS:
        for module in EXPERT_PROVIDERS:
            try:
                importlib.import_module(module)
            except ImportError as exc:  # the planners package is optional for the env ...
                missing = exc.name or ""
                if not missing or not (module == missing or module.startswith(missing + ".")):
                    raise  # ... but an import that fails inside it is a real error
    if name not in EXPERTS:
        known = ", ".join(sorted(EXPERTS)) or "none registered (is the planners package installed?)"
        raise ValueError(f"expert {name!r}: unknown; expected one of {known}")
    return EXPERTS[name](**options)
