"""Lean inference: an SB3 MLP policy's deterministic action as NumPy matrix products.

``model.predict(obs, deterministic=True)`` of stable-baselines3 costs about 0.1–0.5 ms a call on
this project's machine: most of it converts the observation to a torch tensor, checks its
shape and runs torch's dispatch for a net of two 128-unit layers, whose arithmetic is a few
microseconds. A deployed policy runs only that arithmetic, so the benchmark does too
(``mcdpr benchmark --inference lean``, the default): :func:`lean_policy` reads the weights
once and returns a callable that computes the same action as ``predict`` (to float32
rounding) with about ten NumPy calls.

Supported: a flat Box observation through SB3's ``FlattenExtractor`` or
:class:`agents.features.Standardize`; an MLP of ``Linear`` layers with ``Tanh`` or ``ReLU``;
PPO's (and BC's and DAgger's) Gaussian policy, whose deterministic action is its mean, clipped
to the action space; SAC's squashed Gaussian, ``tanh`` of its mean, rescaled to the action
space. Anything else (a dict observation, as HER's, gSDE, other layers) gives None, and the
caller keeps ``predict``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

ACTIVATIONS = {"Tanh": "tanh", "ReLU": "relu"}


@dataclass(frozen=True)
class Dense:
    """One layer ``act(W x + b)``: ``W (out, in)``, ``b (out,)`` float32, ``act`` in
    ``{"tanh", "relu", ""}``."""

    W: np.ndarray
    b: np.ndarray
    act: str = ""


@dataclass(frozen=True)
class LeanPolicy:
    """The deterministic action of an MLP policy: standardise (when ``mean`` is given), the
    layers, then clip to ``[low, high]`` or, when ``squash``, ``tanh`` rescaled to it."""

    layers: tuple[Dense, ...]
    low: np.ndarray
    high: np.ndarray
    squash: bool = False
    mean: np.ndarray | None = None
    std: np.ndarray | None = None

    def __call__(self, obs: Any) -> np.ndarray:
        """The action ``(A,)`` float32 for one observation ``(D,)``."""
        x = np.asarray(obs, dtype=np.float32).reshape(-1)
        if self.mean is not None:
            x = (x - self.mean) / self.std
        for layer in self.layers:
            x = layer.W @ x + layer.b
            if layer.act == "tanh":
                x = np.tanh(x)
            elif layer.act == "relu":
                x = np.maximum(x, np.float32(0.0))
        if self.squash:
            return self.low + np.float32(0.5) * (np.tanh(x) + np.float32(1.0)) * (
                self.high - self.low)
        return np.clip(x, self.low, self.high)


def _array(t: Any) -> np.ndarray:
    """A torch tensor's values as a writable float32 array."""
    return np.array(t.detach().cpu().numpy(), dtype=np.float32)


def _mlp(modules: Sequence[Any]) -> list[Dense] | None:
    """The layers of a sequence of ``Linear``/activation modules, or None for anything else."""
    layers: list[Dense] = []
    for m in modules:
        name = type(m).__name__
        if name == "Linear":
            bias = _array(m.bias) if m.bias is not None else np.zeros(m.out_features, np.float32)
            layers.append(Dense(_array(m.weight), bias))
        elif name in ACTIVATIONS and layers and not layers[-1].act:
            last = layers[-1]
            layers[-1] = Dense(last.W, last.b, ACTIVATIONS[name])
        else:
            return None
    return layers


def _features(extractor: Any) -> tuple[np.ndarray | None, np.ndarray | None] | None:
    """``(mean, std)`` of a :class:`agents.features.Standardize` extractor, ``(None, None)`` for
    SB3's ``FlattenExtractor``, None for any other."""
    name = type(extractor).__name__
    if name == "FlattenExtractor":
        return None, None
    if name == "Standardize":
        return _array(extractor.mean), _array(extractor.std)
    return None


def lean_policy(model: Any) -> LeanPolicy | None:
    """The :class:`LeanPolicy` of a loaded SB3 PPO or SAC ``model`` whose policy is a plain MLP
    on a flat Box observation, else None (see the module's docstring)."""
    from gymnasium import spaces

    policy = model.policy
    obs_space, act_space = model.observation_space, model.action_space
    if not (isinstance(obs_space, spaces.Box) and len(obs_space.shape) == 1
            and isinstance(act_space, spaces.Box)):
        return None
    low, high = (np.asarray(act_space.low, np.float32), np.asarray(act_space.high, np.float32))
    kind = type(policy).__name__
    if kind in ("ActorCriticPolicy", "MlpPolicy") and hasattr(policy, "mlp_extractor"):
        dist = type(policy.action_dist).__name__
        if dist != "DiagGaussianDistribution" or getattr(policy, "squash_output", False):
            return None
        feats = _features(policy.pi_features_extractor)
        trunk = _mlp(list(policy.mlp_extractor.policy_net))
        head = _mlp([policy.action_net])
        squash = False
    elif kind in ("SACPolicy", "MlpPolicy") and hasattr(policy, "actor"):
        actor = policy.actor
        if getattr(actor, "use_sde", False):
            return None
        feats = _features(actor.features_extractor)
        trunk = _mlp(list(actor.latent_pi))
        head = _mlp([actor.mu])
        squash = True
    else:
        return None
    if feats is None or trunk is None or head is None:
        return None
    return LeanPolicy(tuple(trunk + head), low, high, squash, *feats)
