"""The work budget (``max_iterations``) beside the wall-clock limit: in the plan's stats, in
runs.csv, and per-seed results that do not depend on the time the machine gives a run."""

from __future__ import annotations

import csv
import io

import pytest

from mcdpr_gym.scenario import scenario_from_seed
from planners import batch
from planners.cli import check_max_iterations
from planners.collaborative import plan_scenario

SEED = 3


def _plan_bytes(tmp_path, name: str, max_iterations: int) -> tuple[bytes, dict]:
    plan = plan_scenario(scenario_from_seed(SEED), "adaptive-rrt", seed=SEED, time_limit=300.0,
                         max_iterations=max_iterations)
    path = tmp_path / name
    plan.write(path)
    return path.read_bytes(), plan.stats


def test_same_seed_and_budget_give_the_same_plan_file(tmp_path):
    first, stats = _plan_bytes(tmp_path, "a.json", 5000)
    second, _ = _plan_bytes(tmp_path, "b.json", 5000)
    assert first == second
    assert stats["max_iterations"] == 5000 and 0 < stats["iterations"] <= 5000


def test_a_small_budget_stops_the_search():
    plan = plan_scenario(scenario_from_seed(SEED), "adaptive-rrt", seed=SEED, time_limit=300.0,
                         max_iterations=20)
    assert not plan.success and plan.stats["iterations"] <= 20
    assert "within 20 iterations" in plan.message


def test_budget_in_the_batch_row_and_csv():
    spec = batch.RunSpec("adaptive-rrt", SEED, 300.0, max_iterations=20)
    row = batch.run_one(spec)
    assert row["max_iterations"] == 20 and row["iterations"] <= 20
    parsed = batch.parse_row(next(csv.DictReader(io.StringIO(batch.rows_to_csv([row])))))
    assert parsed["max_iterations"] == 20
    assert "max_iterations" not in batch.RunSpec("adaptive-rrt", SEED, 10.0).key()
    assert spec.key()["max_iterations"] == 20


def test_budget_flag_is_checked():
    assert check_max_iterations(None) is None and check_max_iterations(7) == 7
    with pytest.raises(ValueError, match="--max-iterations"):
        check_max_iterations(0)


def test_a_budget_spent_over_attempts_is_named_in_full():
    """Seed 17 with 5000 iterations: the second attempt gets the 1828 the first left, and the
    message said "no plan within 1828 iterations" for a budget of 5000."""
    plan = plan_scenario(scenario_from_seed(17), seed=17, time_limit=300.0, max_iterations=5000)
    assert not plan.success and plan.stats["attempts"] == 2
    assert plan.message.startswith("no plan within 5000 iterations, the work budget, over 2 "
                                   "attempts (the last: no plan within 1828 iterations)")
