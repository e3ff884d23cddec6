"""The learned RRT sampler: a scene-conditioned density of the bases' configurations, trained on
the base paths of successful searches, mixed into the adaptive sampler; and its data."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("zuko")

from agents.learned_sampler import (
    ROUTE_POINTS,
    draw,
    learned_pool,
    learned_routes,
    learned_sampler,
    load_dataset,
    load_model,
    path_progress,
    save_model,
    scenario_arrays,
    split,
    train_model,
)
from agents.sampler_data import (
    EvalTask,
    base_search,
    build_dataset,
    collect_paths,
    oracle_pool,
    run_eval_task,
    search_checker,
)
from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import plan_scenario
from planners.samplers import MixtureSampler

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "planners"))
from recheck import recheck_plan

SEEDS = list(range(12))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    work = tmp_path_factory.mktemp("sampler")
    rows = collect_paths(SEEDS, work, progress=False, jobs=1)
    assert sum(r["success"] for r in rows) >= 10
    return work, build_dataset(SEEDS, work, command="test")


@pytest.fixture(scope="module", params=["flow", "cvae", "route"])
def model(request, dataset):
    data = load_dataset(dataset[1])
    m, losses = train_model(data, np.arange(len(data.seeds)), request.param, epochs=6,
                            batch_size=256, seed=0)
    assert losses[-1] < losses[0]
    return m


def test_dataset_holds_each_search_path_and_is_not_planned_again(dataset, monkeypatch):
    import agents.sampler_data as sd

    work, path = dataset
    with np.load(path) as z:
        seeds, off, M = z["seeds"], z["offsets"], z["M"]
        assert z["obstacles"].shape == (len(seeds), 10, 3)
    s = int(seeds[3])
    res, _, _ = base_search(s, "paper")
    np.testing.assert_allclose(M[off[3]: off[4]], res.tree.pos[res.path], atol=1e-6)
    monkeypatch.setattr(sd, "run_path_task", lambda task: pytest.fail("searched again"))
    rows = collect_paths(SEEDS, work, progress=False, jobs=1)
    assert [r["seed"] for r in rows] == SEEDS


def test_scene_view_is_normalised_and_the_split_is_by_scene(dataset):
    obs, ends = scenario_arrays(scenario_from_seed(4))
    assert obs.dtype == np.float32 and obs.shape == (10, 3) and ends.shape == (16,)
    assert np.all((obs[:, :2] >= 0) & (obs[:, :2] <= 1)) and np.all((ends >= 0) & (ends <= 1))
    data = load_dataset(dataset[1])
    train, val = split(data, 0.25, 0)
    assert not set(train) & set(val) and len(train) + len(val) == len(data.seeds)


def test_the_encoder_is_permutation_invariant(model):
    import torch

    obs, ends = scenario_arrays(scenario_from_seed(5))
    o = torch.as_tensor(obs)[None]
    m = torch.ones(1, len(obs), dtype=torch.bool)
    e = torch.as_tensor(ends)[None]
    with torch.no_grad():
        c = model.encoder(o, m, e)
        c_perm = model.encoder(o[:, torch.randperm(len(obs))], m, e)
    torch.testing.assert_close(c, c_perm, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("kind", [
    pytest.param("flow", marks=pytest.mark.xfail(
        strict=True, reason="the coupling flow follows its context on one axis only here "
                            "(docs/learning.md): kept as a known weakness, not hidden")),
    "cvae"])
def test_the_model_learns_where_the_scene_puts_the_configurations(kind):
    """Synthetic scenes whose formation sits around their one obstacle: when the obstacle moves,
    the draws must move with it (a condition that ignored the scene could not)."""
    import torch

    from agents.learned_sampler import Dataset

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    S, per = 1000, 4  # many scenes, few rows each: a scene cannot be memorised
    centres = rng.uniform(0.2, 0.8, (S, 2))
    offsets = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])
    scene = np.repeat(np.arange(S), per)
    x = (centres[scene, None, :] + offsets + rng.normal(scale=0.01, size=(S * per, 4, 2)))
    obs = np.concatenate([centres, np.full((S, 1), 0.05)], axis=1)[:, None, :]
    data = Dataset(x.reshape(-1, 8).astype(np.float32), np.zeros(S * per, dtype=np.float32),
                   scene, obs.astype(np.float32),
                   np.full((S, 16), 0.5, dtype=np.float32), np.arange(S),
                   np.arange(0, S * per + 1, per))
    m, _ = train_model(data, np.arange(S), kind, epochs=30, batch_size=128, lr=3e-3, seed=0)
    at = {}
    for c in ((0.3, 0.4), (0.7, 0.6)):
        o = np.array([[*c, 0.05]], dtype=np.float32)
        at[c] = np.median(draw(m, o, data.ends[0], 256, seed=2).reshape(-1, 4, 2), axis=0)
    moved = (at[(0.7, 0.6)] - at[(0.3, 0.4)]).mean(axis=0)
    assert np.all(moved > 0.5 * np.array([0.4, 0.2])), moved  # at least half of the move
    np.testing.assert_allclose(at[(0.3, 0.4)] - at[(0.3, 0.4)].mean(0), offsets, atol=0.05)


def test_samples_spread_the_latent_is_used(model):
    """Draws for one scene differ from each other (no collapse onto one configuration) and
    reproduce per seed."""
    obs, ends = scenario_arrays(scenario_from_seed(6))
    a, b = draw(model, obs, ends, 256, seed=1), draw(model, obs, ends, 256, seed=1)
    np.testing.assert_array_equal(a, b)
    assert np.std(a, axis=0).min() > 0.01  # every coordinate varies (arena units)


def test_the_pool_respects_the_arena_and_keeps_only_valid_configurations(model):
    checker = search_checker(7, "paper")
    pool, info = learned_pool(model, checker, 256, seed=3)
    assert info["drawn"] == 256 and info["kept"] == len(pool) > 0
    assert np.all((pool >= checker.lower) & (pool <= checker.upper))
    for M in pool[:40]:
        assert not checker.state_violations(M).any()  # the NumPy check agrees with the kernel
    assert checker.collision_checks >= 256  # the rejection is counted


def test_lambda_zero_is_the_plain_adaptive_planner(model):
    scn = scenario_from_seed(2)
    plain = plan_scenario(scn, seed=0, time_limit=60.0)
    checker = search_checker(2, "paper")
    mixed = plan_scenario(scn, seed=0, time_limit=60.0,
                          sampler=learned_sampler(model, checker, lam=0.0))
    for key in ("bases", "ee"):
        np.testing.assert_array_equal(plain.waypoints[key], mixed.waypoints[key])
        np.testing.assert_array_equal(plain.trajectory[key], mixed.trajectory[key])


def test_a_plan_with_the_learned_sampler_passes_the_recheck(model):
    scn = scenario_from_seed(9)
    sampler = learned_sampler(model, search_checker(9, "paper"), lam=0.5)
    assert isinstance(sampler, MixtureSampler) and len(sampler.pool) > 0
    plan = plan_scenario(scn, seed=1, time_limit=60.0, sampler=sampler)
    assert plan.success, plan.message
    assert plan.stats["sampler"] == "learned(λ=0.5)"
    assert recheck_plan(plan.to_dict()) == []


def test_model_round_trips_and_bad_files_are_named(model, tmp_path):
    path = save_model(model, tmp_path / "m.pt", {"note": "test"})
    again = load_model(path)
    obs, ends = scenario_arrays(scenario_from_seed(6))
    np.testing.assert_array_equal(draw(model, obs, ends, 16, 1), draw(again, obs, ends, 16, 1))
    assert again.meta == {"note": "test"}
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model")
    with pytest.raises(ValueError, match=r"bad\.pt"):
        load_model(bad)


def test_held_out_runs_share_seeds_and_budgets(model, tmp_path):
    path = save_model(model, tmp_path / "m.pt")
    from mcdpr_gym.io import file_digest

    plain = run_eval_task(EvalTask(100003, "paper", "learned", 0.0, max_iterations=3000))
    res, chk, _ = base_search(100003, "paper", max_iterations=3000)
    assert (plain["success"], plain["iterations"], plain["checks"]) == \
        (res.success, res.iterations, chk.collision_checks)
    mixed = run_eval_task(EvalTask(100003, "paper", "learned", 0.5, str(path), file_digest(path),
                                   max_iterations=3000))
    heur = run_eval_task(EvalTask(100003, "paper", "visibility", 0.5, max_iterations=3000))
    for r in (mixed, heur):
        assert r["pool_kept"] > 0 and r["pool_s"] > 0 and r["cpu_s"] > r["pool_s"]
        assert r["iterations"] <= 3000


def test_path_progress_is_the_share_of_eq15_length_travelled():
    a = np.zeros((3, 4, 2))
    a[1, 0] = [3.0, 4.0]  # base 0 moves 5 m
    a[2, 0] = [3.0, 4.0]
    a[2, 1] = [0.0, 5.0]  # then base 1 moves 5 m
    still = np.zeros((2, 4, 2))
    M = np.concatenate([a, still, a[:2]])
    out = path_progress(M, np.array([0, 3, 5, 7]))
    np.testing.assert_allclose(out, [0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 1.0])


def test_route_model_draws_continuous_routes(dataset):
    """A route's draws follow one another (one base noise per route): consecutive draws of a
    route lie much closer together than draws of different routes at the same progress."""
    data = load_dataset(dataset[1])
    m, _ = train_model(data, np.arange(len(data.seeds)), "route", epochs=6, batch_size=256,
                       seed=0)
    obs, ends = scenario_arrays(scenario_from_seed(6))
    x = draw(m, obs, ends, 4 * ROUTE_POINTS, seed=1).reshape(4, ROUTE_POINTS, 8)
    along = np.linalg.norm(np.diff(x, axis=1), axis=-1).mean()
    across = np.linalg.norm(x[:, None] - x[None], axis=-1)[np.triu_indices(4, 1)].mean()
    assert along < 0.5 * across, (along, across)
    import torch

    with pytest.raises(ValueError, match="progress"):
        m.loss(torch.zeros(2, 8), None, None, None)


def test_oracle_pool_is_a_valid_route_and_free():
    """The upper-bound reference: a solved path of the same scene (another planner seed),
    resampled to η/2 steps, every configuration valid; its making is not counted."""
    checker = search_checker(100003, "paper")
    pool = oracle_pool(100003, "paper", max_iterations=20000)
    eta = checker.preset.planner.eta
    assert len(pool) > 10 and not any(checker.state_violations(M).any() for M in pool)
    assert np.linalg.norm(np.diff(pool, axis=0), axis=-1).max() <= eta / 2 + 1e-9
    np.testing.assert_allclose(pool[-1], checker.scenario.bases_goal)
    row = run_eval_task(EvalTask(100003, "paper", "oracle", 0.5, max_iterations=20000))
    res, chk, _ = base_search(100003, "paper", max_iterations=20000)
    assert row["pool_kept"] == len(pool) and row["pool_s"] < 0.05
    assert (row["iterations"], row["checks"]) != (res.iterations, chk.collision_checks)


def test_planner_parameter_overrides_reach_the_search_and_the_journal_key():
    assert search_checker(3, "paper", {"eta": 0.1}).preset.planner.eta == 0.1
    plain = EvalTask(100003, "paper", "learned", 0.0, max_iterations=2000)
    tuned = EvalTask(100003, "paper", "learned", 0.0, max_iterations=2000,
                     params=(("eta", 0.1),))
    assert "params" not in plain.spec and tuned.spec["params"] == {"eta": 0.1}
    a, b = run_eval_task(plain), run_eval_task(tuned)
    assert (a["iterations"], a["checks"]) != (b["iterations"], b["checks"])


def test_learned_routes_keep_order_and_only_valid_points(dataset):
    """A route model's draws for a walk: ``routes`` routes of at most ROUTE_POINTS points, in
    the workspace, every kept point valid (eq. 2, eq. 3, the arena), in draw order, each draw
    counted as a collision check; a model that draws no routes is refused."""
    data = load_dataset(dataset[1])
    m, _ = train_model(data, np.arange(len(data.seeds)), "route", epochs=6, batch_size=256,
                       seed=0)
    checker = search_checker(100003, "paper")
    routes, info = learned_routes(m, checker, routes=3, seed=2)
    assert len(routes) == 3 and checker.collision_checks == 3 * ROUTE_POINTS
    assert info["kept"] == sum(len(r) for r in routes) > 0
    full = learned_routes(m, search_checker(100003, "paper"), routes=3, seed=2)[0]
    for r, again in zip(routes, full, strict=True):
        assert r.shape[1:] == (4, 2) and len(r) <= ROUTE_POINTS
        np.testing.assert_array_equal(r, again)  # reproducible per seed
        assert np.all((r >= checker.lower) & (r <= checker.upper))
        assert not any(checker.state_violations(M).any() for M in r)
    flow, _ = train_model(data, np.arange(len(data.seeds)), "flow", epochs=1, batch_size=256,
                          seed=0)
    with pytest.raises(ValueError, match="route model"):
        learned_routes(flow, checker)
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="routes must be an integer"):
            learned_routes(m, checker, routes=bad)


def test_walk_tasks_walk_their_source_first():
    """``EvalTask(walk=True)``: the oracle's path walked into the tree reaches the goal in far
    fewer checks than the plain search, and the journal key says it walked."""
    plain = EvalTask(100003, "paper", "oracle", 0.0, max_iterations=20000)
    walked = EvalTask(100003, "paper", "oracle", 0.0, max_iterations=20000, walk=True)
    assert "walk" not in plain.spec and walked.spec["walk"] is True
    a, b = run_eval_task(plain), run_eval_task(walked)
    assert a["success"] and b["success"] and b["walk"] and not a["walk"]
    assert b["checks"] < a["checks"] / 3 and b["pool_kept"] > 10
    vis = run_eval_task(EvalTask(100003, "paper", "visibility", 0.0, max_iterations=20000,
                                 walk=True))
    assert vis["pool_kept"] > 0 and vis["pool_s"] > 0
