"""The planner names of ``mcdpr plan --planner`` and ``mcdpr batch --planners``.

Every planner is a base planner (an object with ``solve(rng, time_limit) -> RRTResult``, the
checker and preset of :class:`planners.rrt.BaseRRT`, and a ``sampler`` with a ``name``); the
end-effector search, smoothing and dense re-check that follow are shared
(:func:`planners.collaborative.plan_scenario`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mcdpr_gym.config import Preset
from mcdpr_gym.model import kernels
from planners.baselines.direct_transcription import (
    DirectTranscriptionPlanner,
    DTSampler,
    casadi_module,
)
from planners.baselines.iterative import IterativePlanner, IterativeSampler
from planners.baselines.ompl_bases import (
    OMPL_PLANNERS,
    OMPLBasePlanner,
    OMPLSampler,
    ompl_modules,
)
from planners.rrt import BaseRRT
from planners.samplers import AdaptiveSampler, GoalBiasSampler, Sampler
from planners.validity import Checker

Factory = Callable[[Checker, Preset, "Sampler | None"], BaseRRT]


@dataclass(frozen=True)
class PlannerSpec:
    """A planner name's one-line description and how to build its base planner."""

    description: str
    make: Factory
    accepts_sampler: bool = True  # whether a custom sampler can replace the default one
    requires: Callable[[], Any] | None = None  # imports the optional extra (ValueError if none)
    prepare: Callable[[], Any] | None = None  # loads the kernels it needs beyond the checker's


def _warm_margins() -> None:
    """The compiled margins of :meth:`Checker.ee_margins` (the iterative baseline's)."""
    if kernels.enabled():
        kernels.warm_up(margins=True)


def _rrt(default: Callable[[Preset], Sampler]) -> Factory:
    def make(checker: Checker, preset: Preset, sampler: Sampler | None) -> BaseRRT:
        return BaseRRT(checker, preset, sampler or default(preset))
    return make


def _ompl(cls: str) -> Factory:
    def make(checker: Checker, preset: Preset, sampler: Sampler | None) -> BaseRRT:
        return OMPLBasePlanner(checker, preset, OMPLSampler(f"ompl-{cls}"), ompl_class=cls)
    return make


PLANNERS: dict[str, PlannerSpec] = {
    "adaptive-rrt": PlannerSpec(
        "the paper's planner: adaptive goal-biased RRT (Algorithms 1–3), the default",
        _rrt(lambda preset: AdaptiveSampler())),
    "goal-bias-rrt": PlannerSpec(
        "the paper's 'without adaptive sampling' row: goal sampled with probability 0.5",
        _rrt(lambda preset: GoalBiasSampler(p=preset.planner.goal_bias))),
}
PLANNERS["iterative"] = PlannerSpec(
    "Iterative Algorithm (Rasheed et al. 2019, our reading): depth-first traversal of "
    "pre-defined moves, best wrench capacity margin first",
    lambda checker, preset, sampler: IterativePlanner(checker, preset, IterativeSampler()),
    accepts_sampler=False, prepare=_warm_margins)
PLANNERS["direct-transcription"] = PlannerSpec(
    "Direct Transcription (Rasheed et al. 2019, our reading): bases, end-effector and tensions "
    "as one NLP (CasADi/IPOPT)",
    lambda checker, preset, sampler: DirectTranscriptionPlanner(checker, preset, DTSampler()),
    accepts_sampler=False, requires=casadi_module)
PLANNERS.update({
    name: PlannerSpec(f"OMPL's {cls} for the bases (optional 'ompl' extra), shared rest",
                      _ompl(cls), accepts_sampler=False, requires=ompl_modules)
    for name, cls in OMPL_PLANNERS.items()
})


def prepare_planner(name: str) -> None:
    """Load (on a cold cache, compile) the kernels planner ``name`` needs beyond the checker's,
    which :mod:`planners.validity` loads at import: called before a plan's clock starts
    (:func:`planners.collaborative.plan_scenario`, and before the CPU time of a batch's run is
    taken). Nothing for an unknown name (the planner's own check reports it)."""
    spec = PLANNERS.get(name)
    if spec is not None and spec.prepare is not None:
        spec.prepare()


def make_base_planner(name: str, checker: Checker, preset: Preset,
                      sampler: Sampler | None = None) -> BaseRRT:
    """The base planner of ``name``; ``ValueError`` for an unknown name, or a custom sampler
    given to a planner that samples by itself."""
    if name not in PLANNERS:
        raise ValueError(f"planner {name!r}: unknown; expected one of {', '.join(PLANNERS)}")
    spec = PLANNERS[name]
    if sampler is not None and not spec.accepts_sampler:
        raise ValueError(f"planner {name!r}: takes no custom sampler (it samples by itself)")
    return spec.make(checker, preset, sampler)
