"""scripts/bench_bullet.py runs: the env and bare PyBullet in one call, the parts add up."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from mcdpr_gym.envs.core import EnvConfig

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench_bullet.py"


def _bench():
    spec = importlib.util.spec_from_file_location("bench_bullet", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_measure_reports_env_and_bare_rates_and_the_parts_of_a_step():
    r = _bench().measure(EnvConfig(physics_hz=60.0), steps=5, repeats=1)
    assert r["env"] > 0 and r["bare"] > 0
    assert r["ratio"] == pytest.approx(r["env"] / r["bare"])
    assert r["realtime"] == pytest.approx(r["env"] * 0.1)
    parts = dict(r["parts"])
    assert parts["total"] == pytest.approx(sum(v for k, v in parts.items() if k != "total"))
    assert all(v > 0 for k, v in parts.items() if not k.startswith("the rest"))
