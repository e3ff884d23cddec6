"""Behaviour cloning from a Minari dataset of expert demonstrations, into an SB3 policy.

The policy *is* the policy of a stable-baselines3 model (PPO's ``MlpPolicy`` or SAC's), trained
by regression of its deterministic action on the expert's actions (mean squared error, Adam).
So the result warm-starts RL as it is: ``PPO.load(path, env)`` then ``.learn(...)``. Written here
because ``imitation`` pins an old gymnasium and SB3.
"""

from __future__ import annotations

import io
import os
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ALGOS = ("ppo", "sac")


def load_demos(dataset_id: str, successful_only: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(observations (N, D), actions (N, 11))`` float32 of a Minari dataset (the observation
    each action was taken in); episodes whose expert found no plan are left out by default."""
    import minari

    try:
        dataset = minari.load_dataset(dataset_id)
    except FileNotFoundError as exc:
        raise ValueError(f"dataset {dataset_id!r}: no such Minari dataset ({exc})") from None
    obs, act = [], []
    for ep in dataset.iterate_episodes():
        if isinstance(ep.observations, dict):
            raise ValueError(f"dataset {dataset_id!r}: goal-conditioned (Dict) observations; "
                             "behaviour cloning takes the flat-observation envs' datasets")
        if successful_only and "expert_success" in ep.infos and \
                not bool(np.asarray(ep.infos["expert_success"])[0]):
            continue
        obs.append(np.asarray(ep.observations[:-1], dtype=np.float32))
        act.append(np.asarray(ep.actions, dtype=np.float32))
    if not obs:
        raise ValueError(f"dataset {dataset_id!r}: no episode with a successful expert")
    return np.concatenate(obs), np.concatenate(act)


@dataclass
class BCResult:
    model: Any  # the SB3 model whose policy was trained
    losses: list[float] = field(default_factory=list)  # mean training loss per epoch


def _deterministic_action(policy: Any, obs: Any) -> Any:
    """The policy's deterministic action, differentiable (PPO: the Gaussian's mean; SAC: the
    squashed mean)."""
    if hasattr(policy, "actor"):  # SAC
        return policy.actor(obs, deterministic=True)
    return policy.get_distribution(obs).distribution.mean


def standardizer_kwargs(obs: np.ndarray, floor: float = 1e-3) -> dict[str, Any]:
    """``policy_kwargs`` entries for a policy that standardises its input with the mean and std
    of ``obs (N, D)`` (the std at least ``floor``): :class:`agents.features.Standardize`."""
    from agents.features import Standardize

    obs = np.asarray(obs, dtype=np.float64)
    return {"features_extractor_class": Standardize,
            "features_extractor_kwargs": {"mean": obs.mean(0).tolist(),
                                          "std": np.maximum(obs.std(0), floor).tolist()}}


def make_model(algo: str, env: Any, seed: int, **kwargs: Any) -> Any:
    """A fresh SB3 model of ``algo`` on ``env`` (``kwargs`` go to its constructor)."""
    from stable_baselines3 import PPO, SAC

    if algo not in ALGOS:
        raise ValueError(f"algo = {algo!r}: expected one of {', '.join(ALGOS)}")
    cls = PPO if algo == "ppo" else SAC
    return cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)


def train_bc(obs: np.ndarray, actions: np.ndarray, env: Any, algo: str = "ppo",
             epochs: int = 50, batch_size: int = 64, lr: float = 1e-3, seed: int = 0,
             model_kwargs: dict[str, Any] | None = None, model: Any = None,
             progress: bool = False) -> BCResult:
    """Fit the policy of a new ``algo`` model on ``env`` to ``(obs, actions)``; the batches are
    shuffled by a generator of ``seed`` (torch's, for the weights, too). ``model``: an SB3
    model of ``algo`` to train further instead of a new one (DAgger's warm start; ``env`` and
    ``model_kwargs`` are then unused). ``progress``: a bar over the epochs, with the loss."""
    import torch
    from tqdm import tqdm

    if len(obs) != len(actions) or len(obs) == 0:
        raise ValueError(f"obs, actions: expected the same non-zero length, got {len(obs)}, "
                         f"{len(actions)}")
    torch.manual_seed(seed)
    if model is None:
        model = make_model(algo, env, seed, **(model_kwargs or {}))
    policy = model.policy
    params = list(policy.actor.parameters()) if hasattr(policy, "actor") else \
        list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    opt = torch.optim.Adam(params, lr=lr)
    rng = np.random.default_rng(seed)
    X, Y = torch.as_tensor(obs), torch.as_tensor(actions)
    losses = []
    policy.set_training_mode(True)
    bar = tqdm(range(epochs), desc="bc", unit="epoch", disable=not progress)
    for _ in bar:
        order = rng.permutation(len(X))
        total = 0.0
        for k in range(0, len(X), batch_size):
            idx = torch.as_tensor(order[k: k + batch_size])
            pred = _deterministic_action(policy, X[idx])
            loss = torch.mean((pred - Y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        losses.append(total / len(X))
        bar.set_postfix(loss=f"{losses[-1]:.4f}")
    policy.set_training_mode(False)
    return BCResult(model, losses)


def save_sb3(model: Any, path: str | Path) -> Path:
    """Save an SB3 model as its zip at ``path`` (``.zip`` added when missing), atomically: a
    crash leaves the old file or the new one, never half a file
    (:func:`mcdpr_gym.io.atomic_target`); the path written."""
    from mcdpr_gym.io import atomic_target

    path = model_path(path)
    buf = io.BytesIO()
    model.save(buf)
    with atomic_target(path) as tmp, open(tmp, "wb") as f:
        f.write(reproducible_zip(buf.getvalue()))
        f.flush()
        os.fsync(f.fileno())  # on disk before it replaces the old file
    return path


ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)  # every entry's time stamp in a saved model (the zip minimum)
_ADDRESS = re.compile(rb" at 0x[0-9a-f]+")  # object addresses in the readable reprs of "data"


def reproducible_zip(raw: bytes) -> bytes:
    """SB3's model zip ``raw`` made the same bytes for the same model: every entry stamped
    :data:`ZIP_EPOCH` (SB3 stamps some with the wall clock), and the object addresses that the
    readable reprs in ``data`` carry (``<function … at 0x7f…>``) dropped. SB3 loads those
    entries from their ``:serialized:`` fields, which are left as they are; the weights were
    identical already. A model saved after ``learn`` still differs in what SB3 records of that
    run (``start_time``, the episodes' wall-clock times, ``tensorboard_log``): ``mcdpr bc`` and
    ``dagger`` models are byte-reproducible, ``mcdpr train`` models are not."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(raw)) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "data":
                data = _ADDRESS.sub(b"", data)
            entry = zipfile.ZipInfo(info.filename, date_time=ZIP_EPOCH)
            entry.compress_type, entry.external_attr = info.compress_type, info.external_attr
            dst.writestr(entry, data)
    return out.getvalue()


MAX_SB3_SEED = 2**32 - 1  # SB3's set_random_seed calls np.random.seed, which takes no more


# What SB3's ``load`` raises for a file that is not a model of its class: not a zip
# (ValueError), no "data" in it (AssertionError), another algorithm's policy (TypeError,
# AttributeError, KeyError)
SB3_LOAD_ERRORS = (ValueError, TypeError, AssertionError, KeyError, AttributeError)


def load_ppo(path: str | Path, env: Any = None, flag: str = "init") -> Any:
    """The PPO model (a bc or dagger zip) in ``path``; ``ValueError`` naming ``flag`` when the
    file is not one that ``env`` can run (SB3 raises several kinds of error for a wrong file)."""
    from stable_baselines3 import PPO

    try:
        return PPO.load(path, env=env, device="cpu")
    except SB3_LOAD_ERRORS as exc:
        raise ValueError(f"{flag} {path}: not a PPO model for this env ({type(exc).__name__}: "
                         f"{exc})") from None


def model_path(path: str | Path) -> Path:
    """The file :func:`save_sb3` writes for ``path``: ``path`` itself when it ends in ``.zip``
    or is an existing device or pipe (``/dev/null``: written in place), else ``path + ".zip"``
    (SB3 adds ``.zip`` only to a name without any suffix; ours is added to ``m.v1`` too)."""
    path = Path(path)
    if path.suffix == ".zip" or (path.exists() and not path.is_file() and not path.is_dir()):
        return path
    return path.with_name(path.name + ".zip")


def save_bc(result: BCResult, path: str | Path) -> Path:
    """Save the model (SB3's zip, :func:`save_sb3`); reload with ``PPO.load`` / ``SAC.load``."""
    return save_sb3(result.model, path)
