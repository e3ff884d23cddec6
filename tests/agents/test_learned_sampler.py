"""The learned RRT sampler: a CVAE trained on expert plans, mixed into the adaptive sampler."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from agents.learned_sampler import (
    CVAE,
    LearnedSampler,
    condition,
    plan_samples,
    train_cvae,
)
from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import plan_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "planners"))
from recheck import recheck_plan


@pytest.fixture(scope="module")
def model():
    xs, cs = [], []
    for seed in (2, 8, 9):
        plan = plan_scenario(scenario_from_seed(seed), seed=seed, time_limit=20.0)
        assert plan.success
        x, c = plan_samples(plan)
        xs.append(x)
        cs.append(c)
    m, losses = train_cvae(np.concatenate(xs), np.concatenate(cs), epochs=60, seed=0)
    assert losses[-1] < 0.5 * losses[0]
    return m


def test_condition_and_samples_are_normalised():
    scn = scenario_from_seed(4)
    c = condition(scn)
    assert c.dtype == np.float32 and c.shape == (8 + 8 + 3 * len(scn.obstacles),)
    assert np.all((c >= 0) & (c <= 1))


def test_lambda_zero_is_the_plain_adaptive_planner(model):
    scn = scenario_from_seed(2)  # plans in seconds: far from the (wall-clock) time limit
    plain = plan_scenario(scn, seed=0, time_limit=60.0)
    mixed = plan_scenario(scn, seed=0, time_limit=60.0,
                          sampler=LearnedSampler(model, scn, lam=0.0))
    assert plain.success == mixed.success
    for key in ("bases", "ee"):
        np.testing.assert_array_equal(plain.waypoints[key], mixed.waypoints[key])
        np.testing.assert_array_equal(plain.trajectory[key], mixed.trajectory[key])


def test_learned_sampler_plugs_into_the_rrt_and_the_plan_passes_the_recheck(model):
    scn = scenario_from_seed(2)
    sampler = LearnedSampler(model, scn, lam=0.5)
    plan = plan_scenario(scn, seed=1, time_limit=60.0, sampler=sampler)
    assert plan.success, plan.message
    assert plan.stats["sampler"] == "learned(λ=0.5)"
    assert recheck_plan(plan.to_dict()) == []
    pool = sampler.pool()
    assert pool.shape == (512, 4, 2) and np.all(np.isfinite(pool))


def test_model_round_trips_and_bad_lambda_is_refused(model, tmp_path):
    path = model.save(tmp_path / "cvae.pt")
    again = CVAE.load(path)
    c = condition(scenario_from_seed(6))
    np.testing.assert_array_equal(model.sample(c, 16, seed=1), again.sample(c, 16, seed=1))
    with pytest.raises(ValueError, match="lam"):
        LearnedSampler(model, scenario_from_seed(6), lam=1.5)
