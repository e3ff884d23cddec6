"""The committed checkpoints: their README records the sha256 of every file, the SB3 policies
run in `mcdpr benchmark`, and the learned sampler draws valid configurations in the arena."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from mcdpr_gym.cli import main
from mcdpr_gym.io import file_digest

CHECKPOINTS = Path(__file__).resolve().parents[2] / "checkpoints"
POLICIES = ("bc", "ppo", "sac", "her")


def recorded_digests() -> dict[str, str]:
    """``file name -> sha256`` from the table of checkpoints/README.md."""
    text = (CHECKPOINTS / "README.md").read_text()
    return dict(re.findall(r"^\| `([\w.\-]+)` \|.*\| `([0-9a-f]{16})` \|$", text, re.M))


def test_readme_records_every_checkpoint_and_its_digest():
    digests = recorded_digests()
    files = sorted(p.name for p in CHECKPOINTS.iterdir() if p.suffix in (".zip", ".pt"))
    assert sorted(digests) == files
    for name, digest in digests.items():
        assert file_digest(CHECKPOINTS / name) == digest, name


def test_committed_policies_run_in_the_benchmark(tmp_path):
    agents = ",".join(f"{k}={CHECKPOINTS / (k + '.zip')}" for k in POLICIES)
    out = tmp_path / "bench"
    assert main(["benchmark", "--agents", agents, "--episodes", "1", "--max-episode-steps",
                 "30", "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    table = (out / "table.md").read_text()
    for name in POLICIES:
        assert f"| {name} | 1 |" in table


def test_committed_sampler_draws_valid_configurations_inside_the_arena():
    from agents.learned_sampler import POOL, learned_pool, load_model
    from agents.sampler_data import search_checker

    checker = search_checker(100000, "paper")
    pool, info = learned_pool(load_model(CHECKPOINTS / "sampler_flow.pt"), checker, POOL, seed=0)
    assert info["drawn"] == POOL and 0.2 * POOL < len(pool) <= POOL
    assert np.all((pool >= checker.lower) & (pool <= checker.upper))
    assert not any(checker.state_violations(M).any() for M in pool[:50])
