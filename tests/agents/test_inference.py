"""Lean inference (agents.inference): the NumPy forward of an SB3 policy's weights gives SB3's
deterministic action, and the benchmark acts with it."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch
from stable_baselines3 import PPO, SAC

from agents.benchmark import EpisodeTask, parse_agents, run_task
from agents.features import Standardize
from agents.inference import LeanPolicy, lean_policy
from mcdpr_gym.cli import main

CHECKPOINTS = Path(__file__).resolve().parents[2] / "checkpoints"
KINEMATIC = "mcdpr_gym/MCDPRKinematic-v0"


def _perturbed(model, seed: int = 0):
    """``model`` with every weight of its policy redrawn, so that no layer is the identity and
    the action head is far from zero (an untrained head would hide a missing layer)."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.policy.parameters():
            scale = 2.0 / np.sqrt(p.shape[1]) if p.dim() == 2 else 0.5
            p.copy_(torch.randn(p.shape, generator=gen) * scale)
    return model


def _observations(model, n: int = 200, seed: int = 1) -> np.ndarray:
    shape = model.observation_space.shape
    return np.random.default_rng(seed).normal(scale=2.0, size=(n, *shape)).astype(np.float32)


def _agree(model, lean: LeanPolicy, atol: float = 2e-5) -> None:
    obs = _observations(model)
    ref = np.array([model.predict(o, deterministic=True)[0] for o in obs])
    out = np.array([lean(o) for o in obs])
    assert out.dtype == np.float32 and out.shape == ref.shape
    np.testing.assert_allclose(out, ref, atol=atol, rtol=0)
    inside = (ref > model.action_space.low + 1e-3) & (ref < model.action_space.high - 1e-3)
    assert inside.mean() > 0.1  # not only clipped values to agree on
    assert (np.ptp(ref, axis=0) > 1e-3).mean() > 0.5  # the actions vary


def test_ppo_mlp_policy_matches_predict_including_the_clip():
    model = _perturbed(PPO("MlpPolicy", "Pendulum-v1", device="cpu", seed=0,
                           policy_kwargs={"net_arch": [32, 16]}))
    lean = lean_policy(model)
    assert lean is not None and not lean.squash and len(lean.layers) == 3
    _agree(model, lean)
    obs = _observations(model)
    acts = np.array([lean(o) for o in obs])
    assert np.isclose(np.abs(acts), 2.0).mean() > 0.05  # Pendulum's ±2 N·m clip is exercised


def test_ppo_with_a_standardising_extractor_and_relu_matches_predict():
    env = gym.make(KINEMATIC)
    dim = env.observation_space.shape[0]
    rng = np.random.default_rng(3)
    kwargs = {"net_arch": [64, 64], "activation_fn": torch.nn.ReLU,
              "features_extractor_class": Standardize,
              "features_extractor_kwargs": {"mean": rng.normal(size=dim).tolist(),
                                            "std": rng.uniform(0.5, 3.0, size=dim).tolist()}}
    model = _perturbed(PPO("MlpPolicy", env, device="cpu", seed=0, policy_kwargs=kwargs), 1)
    lean = lean_policy(model)
    assert lean is not None and lean.mean is not None and lean.layers[0].act == "relu"
    _agree(model, lean)


def test_sac_squashed_policy_matches_predict_on_an_asymmetric_action_space():
    env = gym.make("MountainCarContinuous-v0")
    env = gym.wrappers.RescaleAction(env, min_action=np.float32(-0.5), max_action=np.float32(3.0))
    model = _perturbed(SAC("MlpPolicy", env, device="cpu", seed=0, learning_starts=0,
                           policy_kwargs={"net_arch": [32, 32]}), 2)
    lean = lean_policy(model)
    assert lean is not None and lean.squash
    _agree(model, lean)


def test_committed_policies_act_as_predict_does():
    for name in ("bc_level0", "dagger_level0", "ppo_level0"):
        model = PPO.load(CHECKPOINTS / f"{name}.zip", device="cpu")
        lean = lean_policy(model)
        assert lean is not None, name
        _agree(model, lean)
    sac = SAC.load(CHECKPOINTS / "sac.zip", device="cpu")
    lean = lean_policy(sac)
    assert lean is not None
    _agree(sac, lean)


def test_policies_it_cannot_run_are_left_to_predict():
    dict_env = gym.wrappers.FilterObservation(
        gym.make("mcdpr_gym/MCDPRGoalKinematic-v0"), ["observation", "desired_goal"])
    assert lean_policy(PPO("MultiInputPolicy", dict_env, device="cpu")) is None
    elu = PPO("MlpPolicy", "Pendulum-v1", device="cpu",
              policy_kwargs={"activation_fn": torch.nn.ELU})
    assert lean_policy(elu) is None
    assert lean_policy(PPO("MlpPolicy", "Pendulum-v1", device="cpu", use_sde=True)) is None


def test_benchmark_acts_lean_by_default_with_the_same_episode_as_predict(tmp_path, capsys):
    path = CHECKPOINTS / "dagger_level0.zip"
    rows = {}
    for how in ("lean", "sb3"):
        (agent,) = parse_agents(f"dagger={path}", inference=how)
        task = EpisodeTask(agent, 100000, KINEMATIC, 60, 0)
        assert ("inference" in task.spec) == (how == "lean")  # journals before it: predict
        rows[how] = run_task(task)
    assert rows["lean"]["termination"] == rows["sb3"]["termination"]
    for key in ("steps", "path_length_m"):
        assert rows["lean"][key] == pytest.approx(rows["sb3"][key], rel=1e-4), key
    assert rows["lean"]["steps"] > 5
    out = tmp_path / "bench"
    assert main(["benchmark", "--agents", f"zero,dagger={path}", "--episodes", "1",
                 "--difficulty", "0", "--max-episode-steps", "20", "--out", str(out),
                 "--jobs", "1", "--quiet"]) == 0
    table = (out / "table.md").read_text()
    assert "dagger by the NumPy forward of its weights" in table
    with pytest.raises(ValueError, match="--inference 'fast'"):
        parse_agents(f"dagger={path}", inference="fast")
    capsys.readouterr()
