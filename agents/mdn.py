"""A mode-seeking policy: a mixture density network (Bishop 1994) on the scene observation.

Behaviour cloning by mean squared error averages the modes of its labels: where the expert's
plans pass an obstacle on either side, the mean of the two drives into it (docs/learning.md,
"DAgger at level 2: why it fails"). Here the policy is a mixture of ``K`` Gaussians with
diagonal covariances over the 11-D action, its weights, means and standard deviations the
outputs of an MLP on the standardised observation, trained by the negative log-likelihood of
the expert's labels. It acts with the mean of its most probable component (a mode, not the
average of the modes).

The input is :class:`agents.scene.SceneObservation`'s (``route`` as saved), so the file holds
everything a run needs: the weights, the input's mean and std, the net's shape and whether the
route block is in the input. ``mcdpr benchmark --agents mdn=FILE.pt`` runs it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

ACTION_DIM = 11
LOG_STD_RANGE = (-5.0, 1.0)  # the components' log standard deviations are clamped to this


class MDN(nn.Module):
    """``K`` diagonal Gaussians over the action, from an MLP (tanh) on the standardised input."""

    def __init__(self, mean: Sequence[float], std: Sequence[float], hidden: Sequence[int],
                 components: int) -> None:
        super().__init__()
        self.mean: torch.Tensor
        self.std: torch.Tensor
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))
        self.hidden, self.components = [int(h) for h in hidden], int(components)
        layers: list[nn.Module] = []
        n = len(mean)
        for h in self.hidden:
            layers += [nn.Linear(n, h), nn.Tanh()]
            n = h
        self.trunk = nn.Sequential(*layers)
        self.head = nn.Linear(n, self.components * (1 + 2 * ACTION_DIM))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(log_weights (N, K), means (N, K, 11), log_stds (N, K, 11))`` of inputs
        ``x (N, D)``."""
        out = self.head(self.trunk((x.float() - self.mean) / self.std))
        k = self.components
        logits = out[:, :k]
        mu = out[:, k: k + k * ACTION_DIM].reshape(-1, k, ACTION_DIM)
        log_std = out[:, k + k * ACTION_DIM:].reshape(-1, k, ACTION_DIM).clamp(*LOG_STD_RANGE)
        return torch.log_softmax(logits, dim=-1), mu, log_std

    def nll(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Mean negative log-likelihood of the actions ``y (N, 11)`` at inputs ``x (N, D)``."""
        logw, mu, log_std = self(x)
        z = (y[:, None, :] - mu) / log_std.exp()
        comp = -0.5 * (z ** 2).sum(-1) - log_std.sum(-1) - 0.5 * ACTION_DIM * np.log(2 * np.pi)
        return -torch.logsumexp(logw + comp, dim=-1).mean()

    def mode_action(self, x: torch.Tensor) -> torch.Tensor:
        """The mean of the most probable component at each input, clipped to [−1, 1]."""
        logw, mu, _ = self(x)
        k = logw.argmax(dim=-1)
        return mu[torch.arange(len(mu)), k].clamp(-1.0, 1.0)


@dataclass
class MDNResult:
    model: MDN
    route: bool  # the input holds the route block of agents.scene
    losses: list[float] = field(default_factory=list)  # mean training NLL per epoch


def train_mdn(obs: np.ndarray, actions: np.ndarray, hidden: Sequence[int] = (256, 256),
              components: int = 5, epochs: int = 20, batch_size: int = 256, lr: float = 1e-3,
              seed: int = 0, route: bool = False, floor: float = 1e-3,
              model: MDN | None = None) -> MDNResult:
    """Fit an MDN to ``(obs (N, D), actions (N, 11))`` by Adam on the NLL; batches shuffled by
    a generator of ``seed`` (torch's, for the weights); the input standardised by the mean and
    std (at least ``floor``) of ``obs``. ``model``: one to train further instead."""
    if len(obs) != len(actions) or len(obs) == 0:
        raise ValueError(f"obs, actions: expected the same non-zero length, got {len(obs)}, "
                         f"{len(actions)}")
    if components < 1:
        raise ValueError(f"components = {components!r}: expected an integer >= 1")
    torch.manual_seed(seed)
    X = torch.as_tensor(np.asarray(obs, np.float32))
    Y = torch.as_tensor(np.asarray(actions, np.float32))
    if model is None:
        o = np.asarray(obs, dtype=np.float64)
        model = MDN(o.mean(0).tolist(), np.maximum(o.std(0), floor).tolist(), hidden,
                    components)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    rng = np.random.default_rng(seed)
    losses = []
    model.train()
    for _ in range(epochs):
        order = rng.permutation(len(X))
        total = 0.0
        for k in range(0, len(X), batch_size):
            idx = torch.as_tensor(order[k: k + batch_size])
            loss = model.nll(X[idx], Y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        losses.append(total / len(X))
    model.eval()
    return MDNResult(model, route, losses)


def save_mdn(result: MDNResult, path: str | Path) -> Path:
    """Save weights, input statistics, shape and ``route`` (a torch file), atomically
    (:func:`mcdpr_gym.io.atomic_target`)."""
    from mcdpr_gym.io import atomic_target

    path = Path(path)
    m = result.model
    with atomic_target(path) as tmp:
        torch.save({"format": "mcdpr-mdn/1", "state": m.state_dict(), "hidden": m.hidden,
                    "components": m.components, "dim": int(m.mean.shape[0]),
                    "route": result.route}, tmp)
    return path


def load_mdn(path: str | Path) -> MDNResult:
    """The model of :func:`save_mdn`; ``ValueError`` for another file."""
    try:
        doc = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for a foreign file
        first = (str(exc).strip().splitlines() or [""])[0]
        raise ValueError(f"{path}: not an MDN policy file ({type(exc).__name__}: {first})"
                         ) from None
    if not isinstance(doc, dict) or doc.get("format") != "mcdpr-mdn/1":
        raise ValueError(f"{path}: not an MDN policy file (format mcdpr-mdn/1)")
    d = int(doc["dim"])
    model = MDN([0.0] * d, [1.0] * d, doc["hidden"], doc["components"])
    model.load_state_dict(doc["state"])
    model.eval()
    return MDNResult(model, bool(doc["route"]))


def mdn_policy(result: MDNResult, env: Any) -> Callable[[Any], np.ndarray]:
    """The policy of an MDN on ``env`` (an unwrapped-observation env): at each step the scene
    block (and route block) of the env's observation and current scenario, then the mode
    action."""
    from agents.scene import route_block, scenario_guide, scene_block

    cache: dict[str, Any] = {}

    def policy(obs: Any) -> np.ndarray:
        scn = env.unwrapped.scenario
        parts = [np.asarray(obs, np.float32),
                 scene_block(obs, scn.obstacles, scn.target_obstacle)]
        if result.route:
            if cache.get("scenario") is not scn:
                cache.update(scenario=scn, guide=scenario_guide(scn))
            parts.append(route_block(obs, cache["guide"]))
        x = torch.as_tensor(np.concatenate(parts)[None])
        with torch.no_grad():
            return result.model.mode_action(x)[0].numpy()
    return policy
