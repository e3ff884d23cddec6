"""DAgger with the planner expert (agents/dagger.py): the dataset grows with the learner's own
states labelled by the expert, it is reproducible per seed, bad arguments are refused by name,
and `mcdpr dagger` writes a model that `mcdpr benchmark` runs."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym

from agents.dagger import (
    DAggerConfig,
    PlanLabeller,
    dataset_digest,
    expert_generator,
    nearest_sample,
    rollout,
    run_dagger,
    sb3_policy,
)
from mcdpr_gym.cli import main

KINEMATIC = "mcdpr_gym/MCDPRKinematic-v0"
# two rounds at level 0, round 1 the learner alone (β = 0): its rows are its own states
TINY = {"difficulty": 0, "rounds": 2, "episodes_per_round": 2, "beta0": 1.0, "beta_decay": 0.0,
        "epochs": 2, "eval_episodes": 0, "max_episode_steps": 40, "net": (16, 16)}


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """Training on one thread: a multi-threaded BLAS may split its sums differently under load
    (the models of two runs then differ in the last bits, and so do the learners' states)."""
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


@pytest.fixture(scope="module")
def tiny_run():
    return run_dagger(DAggerConfig(**TINY), progress=False)


def _expert_rollout(seed: int) -> np.ndarray:
    """The observations of the plain expert's episode on the level-0 scenario of ``seed``."""
    env = gym.make(KINEMATIC, difficulty=0, max_episode_steps=40, expert="adaptive-rrt")
    obs, _ = env.reset(seed=seed, options={"scenario_seed": seed})
    out = [obs]
    while True:
        obs, _, term, trunc, _ = env.step(env.unwrapped.expert_action())
        if term or trunc:
            return np.stack(out)
        out.append(obs)


def test_the_dataset_grows_with_the_learners_states_labelled_by_the_expert(tiny_run):
    ds, hist = tiny_run.dataset, tiny_run.history
    assert [h["rows"] for h in hist] == np.cumsum([h["new_rows"] for h in hist]).tolist()
    assert all(h["new_rows"] > 0 for h in hist)
    first, second = ds["round"] == 0, ds["round"] == 1
    assert first.sum() == hist[0]["new_rows"] and second.sum() == hist[1]["new_rows"]
    assert not ds["learner"][first].any()  # round 0: the expert's own rollouts
    assert ds["learner"][second].all()  # round 1 (β = 0): every action the learner's
    assert np.isfinite(ds["actions"]).all() and np.abs(ds["actions"]).max() <= 1.0
    # the new rows are the states the round-0 learner visits, not the expert's states ...
    cfg = DAggerConfig(**TINY)
    model0 = run_dagger(DAggerConfig(**{**TINY, "rounds": 1}), progress=False).model
    env = gym.make(KINEMATIC, difficulty=0, max_episode_steps=40)
    labeller = PlanLabeller()
    rng = np.random.default_rng(7)
    for seed in cfg.train_seeds(1):
        mine = ds["seed"] == seed
        replay = rollout(env, labeller, sb3_policy(model0), 0.0, rng, seed,
                         expert_generator(cfg.seed, seed))
        np.testing.assert_array_equal(ds["obs"][mine], replay["obs"])
        # ... labelled with the expert's action at each of them
        np.testing.assert_array_equal(ds["actions"][mine], replay["actions"])
        expert = _expert_rollout(seed)
        n = min(len(expert), int(mine.sum()))
        assert np.abs(ds["obs"][mine][1:n] - expert[1:n]).max() > 1e-3
    labels = ds["actions"][second]
    taken = np.stack([model0.predict(o, deterministic=True)[0] for o in ds["obs"][second]])
    assert np.abs(labels - taken).max() > 1e-3  # the labels are not the learner's actions


def test_the_expert_replans_when_the_learner_drifts_from_its_plan():
    env = gym.make(KINEMATIC, difficulty=0)
    env.reset(seed=3, options={"scenario_seed": 3})
    u = env.unwrapped
    labeller = PlanLabeller(drift=0.15, resync=0.05)
    labeller.reset(u.scenario, u.active_preset, u.config, np.random.default_rng(0))
    assert labeller.stats.plans == 1
    state = u.state
    a = labeller.label(state)
    assert labeller.stats.plans == 1 and labeller.stats.retimes == 0 and a.shape == (11,)
    far = {**state, "bases": state["bases"] + np.array([0.0, 0.2, 0.0])}
    labeller.label(far)  # 0.2 m off every base: a new plan from there
    assert labeller.stats.plans == 2
    np.testing.assert_allclose(labeller.tracker.bases[0, :, :2], far["bases"][:, :2], atol=1e-9)
    near = {**far, "bases": far["bases"] + np.array([0.08, 0.0, 0.0])}
    labeller.label(near)  # 8 cm: re-timed onto the new plan, no plan
    assert labeller.stats.plans == 2 and labeller.stats.retimes == 1


def test_the_path_following_expert_labels_a_state_the_same_whatever_its_clock():
    """With ``resync`` ~0 the expert re-times onto the nearest plan sample at every label, and
    with ``lookahead`` it pulls towards the plan ahead: its label is a function of the state
    (given the plan), not of the steps taken, and it says "go" at the start, where the plan
    itself is still at rest (a clock that has run on: re-timed onto the start)."""
    env = gym.make(KINEMATIC, difficulty=0)
    env.reset(seed=3, options={"scenario_seed": 3})
    u = env.unwrapped
    labels = []
    for steps_before in (5, 12):
        labeller = PlanLabeller(resync=1e-4, lookahead=0.5)
        labeller.reset(u.scenario, u.active_preset, u.config, np.random.default_rng(0))
        for _ in range(steps_before):
            labeller.label(u.state)  # the clock runs, the state stays
        labels.append(labeller.label(u.state))
    np.testing.assert_array_equal(labels[0], labels[1])
    assert np.abs(labels[0][:8:2]).max() > 0.05  # the bases are told to move


def test_the_expert_keeps_the_shortest_of_its_candidate_plans():
    env = gym.make(KINEMATIC, difficulty=0)
    env.reset(seed=3, options={"scenario_seed": 3})
    u = env.unwrapped
    lengths = []
    for k in range(3):  # the three plans a 3-candidate search draws, one by one
        one = PlanLabeller()
        rng = np.random.default_rng(0)
        for _ in range(k):
            rng.integers(2**31)
        one.reset(u.scenario, u.active_preset, u.config, rng)
        lengths.append(float(np.linalg.norm(np.diff(one.tracker.bases[..., :2], axis=0),
                                            axis=-1).sum()))
    three = PlanLabeller(candidates=3)
    three.reset(u.scenario, u.active_preset, u.config, np.random.default_rng(0))
    assert three.stats.plans == 3
    got = float(np.linalg.norm(np.diff(three.tracker.bases[..., :2], axis=0), axis=-1).sum())
    assert got == pytest.approx(min(lengths))


def test_dart_noise_moves_the_states_not_the_labels_and_standardize_is_saved(tmp_path):
    cfg = DAggerConfig(**{**TINY, "rounds": 1, "noise": 0.3, "standardize": True,
                          "resync": 1e-4, "lookahead": 0.5})
    res = run_dagger(cfg, progress=False)
    clean = run_dagger(DAggerConfig(**{**TINY, "rounds": 1, "resync": 1e-4,
                                       "lookahead": 0.5}), progress=False)
    noisy_ds, clean_ds = res.dataset, clean.dataset
    n = min(len(noisy_ds["obs"]), len(clean_ds["obs"]))
    assert np.abs(noisy_ds["obs"][1:n] - clean_ds["obs"][1:n]).max() > 1e-3
    assert np.abs(noisy_ds["actions"]).max() <= 1.0 and not noisy_ds["learner"].any()
    from stable_baselines3 import PPO

    from agents.features import Standardize

    path = tmp_path / "m.zip"
    res.model.save(path)
    back = PPO.load(path, device="cpu")
    assert isinstance(back.policy.features_extractor, Standardize)
    np.testing.assert_allclose(back.policy.features_extractor.mean.numpy(),
                               noisy_ds["obs"].mean(0), rtol=1e-4, atol=1e-4)
    obs = noisy_ds["obs"][:5]
    np.testing.assert_array_equal(back.predict(obs, deterministic=True)[0],
                                  res.model.predict(obs, deterministic=True)[0])


def test_nearest_sample_takes_the_latest_of_ties():
    assert nearest_sample(np.array([0.3, 0.1, 0.1, 0.105, 0.5])) == 3
    assert nearest_sample(np.array([0.3, 0.1, 0.2])) == 1


def test_same_seed_same_dataset_byte_for_byte():
    mixed = {**TINY, "beta_decay": 0.5}  # round 1 at β = 0.5: the mixture's draws matter
    first = run_dagger(DAggerConfig(**mixed), progress=False)
    again = run_dagger(DAggerConfig(**mixed), progress=False)
    assert 0 < first.dataset["learner"][first.dataset["round"] == 1].mean() < 1
    assert dataset_digest(again.dataset) == dataset_digest(first.dataset)
    for k, v in first.dataset.items():
        assert again.dataset[k].tobytes() == v.tobytes(), k
    other = run_dagger(DAggerConfig(**{**mixed, "seed": 1}), progress=False)
    assert dataset_digest(other.dataset) != dataset_digest(first.dataset)


@pytest.mark.parametrize("field,value", [
    ("rounds", 0), ("episodes_per_round", -1), ("beta0", 1.5), ("beta_decay", -0.1),
    ("epochs", 0), ("batch_size", 0), ("lr", 0.0), ("drift", float("nan")), ("resync", 0.5),
    ("plan_iterations", 0), ("seed", -1), ("difficulty", 4), ("max_episode_steps", 0),
    ("net", ()), ("planner", "nope"), ("first_seed", 99_998), ("rounds", True),
    ("init", "no/such/model.zip"), ("candidates", 0), ("lookahead", -1.0), ("noise", 2.0),
    ("clearance", -0.1), ("cable_slack", 0.6), ("standardize", 1)])
def test_bad_arguments_are_a_value_error_naming_the_field(field, value):
    with pytest.raises(ValueError, match=rf"^{field} = "):
        DAggerConfig(**{**TINY, field: value})


def test_mcdpr_dagger_writes_a_model_the_benchmark_runs(tmp_path, capsys):
    model = tmp_path / "dagger.zip"
    args = ["dagger", "--difficulty", "0", "--rounds", "1", "--episodes-per-round", "1",
            "--epochs", "1", "--eval-episodes", "1", "--max-episode-steps", "20", "--net",
            "16,16", "--out", str(model), "--quiet"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "mcdpr dagger: 1 round," in out and "1 plans" in out
    for name in ("dataset.npz", "history.json", "learning_curve.png"):
        assert (tmp_path / f"dagger-work/{name}").is_file(), name
    bench = tmp_path / "bench"
    assert main(["benchmark", "--agents", f"dagger={model}", "--episodes", "1", "--difficulty",
                 "0", "--max-episode-steps", "20", "--out", str(bench), "--jobs", "1",
                 "--quiet"]) == 0
    assert "| dagger | 1 |" in (bench / "table.md").read_text()


@pytest.mark.parametrize("argv,message", [
    (["--rounds", "0"], "--rounds = 0"), (["--beta0", "2"], "--beta0 = 2"),
    (["--net", "a"], "--net 'a'"), (["--env", "nope-v0"], "--env 'nope-v0'"),
    (["--planner", "nope"], "--planner = 'nope'")])
def test_mcdpr_dagger_refuses_bad_input_with_one_line(argv, message, tmp_path, capsys):
    assert main(["dagger", *argv, "--out", str(tmp_path / "m.zip")]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_keep_best_returns_the_round_whose_learner_did_best_alone():
    res = run_dagger(DAggerConfig(**{**TINY, "eval_episodes": 1, "max_episode_steps": 30}),
                     progress=False)
    scores = [h["eval_success"] for h in res.history]
    assert res.chosen_round == max(range(len(scores)), key=lambda i: (scores[i], i))
    last = run_dagger(DAggerConfig(**{**TINY, "eval_episodes": 1, "max_episode_steps": 30,
                                      "keep_best": False}), progress=False)
    assert last.chosen_round == TINY["rounds"] - 1


def test_committed_bc_and_dagger_checkpoints_run_in_the_benchmark(tmp_path):
    from pathlib import Path

    ckpt = Path(__file__).resolve().parents[2] / "checkpoints"
    for level in (0, 1, 2):
        out = tmp_path / f"bench{level}"
        agents = f"bc={ckpt}/bc_level{level}.zip,dagger={ckpt}/dagger_level{level}.zip"
        assert main(["benchmark", "--agents", agents, "--episodes", "1", "--difficulty",
                     str(level), "--max-episode-steps", "20", "--out", str(out), "--jobs", "1",
                     "--quiet"]) == 0
        table = (out / "table.md").read_text()
        assert "| bc | 1 |" in table and "| dagger | 1 |" in table
