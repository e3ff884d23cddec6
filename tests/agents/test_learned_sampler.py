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
    collect_plan_samples,
    condition,
    plan_samples,
    train_cvae,
)
from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import plan_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "planners"))
from recheck import recheck_plan


@pytest.fixture(scope="module")
def training(tmp_path_factory):
    work = tmp_path_factory.mktemp("sampler")
    x, c, n = collect_plan_samples([2, 8, 9], work, time_limit=20.0, progress=False, jobs=1)
    assert n == 3
    return work, x, c


@pytest.fixture(scope="module")
def model(training):
    _, x, c = training
    m, losses = train_cvae(x, c, epochs=60, seed=0)
    assert losses[-1] < 0.5 * losses[0]
    return m


def test_a_held_out_run_with_and_without_the_model(model, tmp_path):
    from agents.learned_sampler import EvalTask, run_eval_task
    from mcdpr_gym.io import file_digest

    path = model.save(tmp_path / "cvae.pt")
    plain = run_eval_task(EvalTask(2, 0.0, str(path), 20.0, file_digest(path)))
    mixed = run_eval_task(EvalTask(2, 0.5, str(path), 20.0, file_digest(path)))
    alone = plan_scenario(scenario_from_seed(2), seed=2, time_limit=20.0)
    assert plain["success"] and plain["nodes"] == alone.stats["nodes"]  # λ = 0: the planner
    assert mixed["checks"] > 0 and mixed["cpu_s"] > 0 and mixed["error"] == ""


def test_training_plans_are_saved_and_not_planned_again(training, monkeypatch):
    import agents.learned_sampler as ls

    work, x, c = training
    plan = plan_scenario(scenario_from_seed(8), seed=8, time_limit=20.0)
    x8, _ = plan_samples(plan)
    (path,) = (work / "plans").glob("8-*.npz")
    with np.load(path) as z:
        np.testing.assert_array_equal(z["x"], x8)  # the plan's waypoints, as planned alone
    monkeypatch.setattr(ls, "run_plan_task", lambda task: pytest.fail("planned again"))
    x2, c2, n = collect_plan_samples([2, 8, 9], work, time_limit=20.0, progress=False, jobs=1)
    np.testing.assert_array_equal(x2, x)
    np.testing.assert_array_equal(c2, c)
    assert n == 3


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


def test_the_latent_is_used_samples_spread_along_the_data():
    """Configurations along one segment, one condition: a collapsed posterior would decode every
    sample to the segment's midpoint (the plan's mean configuration, inside an obstacle on most
    paper scenarios); the trained decoder must spread its samples along the segment."""
    rng = np.random.default_rng(0)
    a, b = rng.uniform(0.2, 0.4, 8), rng.uniform(0.6, 0.8, 8)
    t = rng.uniform(0.0, 1.0, 2000)
    x = (a + t[:, None] * (b - a)).astype(np.float32)
    c = np.tile(np.float32([0.1, 0.5, 0.9]), (len(x), 1))
    m, _ = train_cvae(x, c, epochs=40, seed=0)
    s = m.sample(c[0], 512, seed=1)
    t_hat = (s - a) @ (b - a) / np.sum((b - a) ** 2)
    assert np.std(t_hat) > 0.5 * np.std(t)
