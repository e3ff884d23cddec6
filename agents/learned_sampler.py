"""A learned sampling distribution for the bases' RRT that sees the scene (after Ichter,
Harrison, Pavone 2018, and Lai, Ramos 2021): a density of the base configurations ``(4, 2)`` of
successful searches, conditioned on the obstacles and the start and goal formations.

* Scene encoding (:class:`SceneEncoder`): a DeepSets network over the obstacles, permutation
  invariant and for any number of them. Every obstacle ``(x, y, r)`` is seen together with the
  start and goal of the four bases (so the network can place it relative to them), embedded by
  an MLP, and pooled by mean and max; a second MLP maps the pools and the start and goal to the
  context. Coordinates are divided by the arena's size (:func:`scene_arrays`).
* Density: a conditional neural spline flow (``zuko.flows.NSF``, :class:`SceneFlow`) or a
  conditional VAE (:class:`SceneCVAE`) on the same encoder, of the configurations of all plans
  pooled; or a flow of the configuration *at a progress* ``s ∈ [0, 1]`` along the plan
  (:class:`RouteFlow`, progress = the share of the path's eq. 15 length travelled), which
  draws whole routes: one base noise per route, mapped at ``ROUTE_POINTS`` progresses, so
  the draws of a route lie along one continuous curve instead of a cloud over every route of
  the scene. Which one is committed was chosen by measurement on a validation split
  (``scripts/train_learned_sampler.py``, docs/learning.md).
* Use in the planner (:func:`learned_pool`, :func:`learned_sampler`): one batched draw of
  :data:`POOL` configurations per plan, mapped to metres and clipped to the base workspace;
  those that break eq. 2, eq. 3 or the arena are rejected by the compiled checker (and counted
  as collision checks) before they reach the tree; the rest become the pool of a
  :class:`planners.samplers.MixtureSampler` mixed with Algorithm 2 at ``λ``, which keeps the
  planner probabilistically complete. ``λ = 0`` is the adaptive planner, byte for byte.

The training data are the base paths of :mod:`agents.sampler_data`.
"""

from __future__ import annotations

import itertools
import pickle
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mcdpr_gym.scenario import Scenario

POOL = 512  # decoder samples drawn per plan [-]
ROUTE_POINTS = 32  # configurations per route drawn by a RouteFlow [-]
MODELS = ("flow", "cvae", "route")


def _scale(arena: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(arena[:2], dtype=float)
    return lo, np.asarray(arena[2:], dtype=float) - lo


def scene_arrays(obstacles: np.ndarray, starts: np.ndarray, goals: np.ndarray,
                 arena: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The network's view of a scene: obstacles ``(Q, 3)`` ``(x, y, r)`` and the start and goal
    formations ``(16,)``, divided by the arena's size (float32; ``obstacles`` [m] ``(Q, ≥3)``,
    ``starts, goals (4, ≥2)`` [m], ``arena (4,)`` [m])."""
    lo, size = _scale(arena)
    obs = np.asarray(obstacles, dtype=float)[:, :3]
    o = np.column_stack([(obs[:, :2] - lo) / size, obs[:, 2] / size.min()])
    ends = np.concatenate([((np.asarray(starts, dtype=float)[:, :2] - lo) / size).ravel(),
                           ((np.asarray(goals, dtype=float)[:, :2] - lo) / size).ravel()])
    return o.astype(np.float32), ends.astype(np.float32)


def scenario_arrays(scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """:func:`scene_arrays` of a scenario."""
    return scene_arrays(scn.obstacles, scn.bases_start, scn.bases_goal, scn.arena)


def _torch() -> Any:
    import torch

    return torch


def _mlp(n_in: int, n_out: int, hidden: int) -> Any:
    nn = _torch().nn
    return nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                         nn.ReLU(), nn.Linear(hidden, n_out))


def _module_base() -> type:
    return _torch().nn.Module


class SceneEncoder(_module_base()):  # type: ignore[misc]
    """DeepSets context ``(B, context)`` of obstacles ``(B, Q, 3)`` (``mask (B, Q)``: real
    obstacles) and ends ``(B, 16)``."""

    def __init__(self, hidden: int = 64, context: int = 64) -> None:
        super().__init__()
        self.phi = _mlp(3 + 16, hidden, hidden)
        self.rho = _mlp(2 * hidden + 16, context, hidden)

    def forward(self, obs: Any, mask: Any, ends: Any) -> Any:
        torch = _torch()
        B, Q, _ = obs.shape
        h = self.phi(torch.cat([obs, ends[:, None, :].expand(B, Q, 16)], dim=-1))
        m = mask[..., None].to(h.dtype)
        mean = (h * m).sum(1) / m.sum(1).clamp(min=1.0)
        mx = torch.where(m > 0, h, torch.full_like(h, -1e4)).max(1).values
        return self.rho(torch.cat([mean, mx, ends], dim=-1))


class SceneFlow(_module_base()):  # type: ignore[misc]
    """A conditional neural spline flow of configurations ``(B, 8)`` (normalised)."""

    kind = "flow"
    extra_context = 0  # inputs of the flow's condition besides the scene's context

    def __init__(self, hidden: int = 128, context: int = 64, transforms: int = 4,
                 passes: int = 2) -> None:
        super().__init__()
        import zuko

        self.config = {"hidden": hidden, "context": context, "transforms": transforms,
                       "passes": passes}
        self.encoder = SceneEncoder(64, context)
        # passes = 2: coupling transforms, whose inverse (sampling) takes two network passes
        # instead of one per feature (8× cheaper than the autoregressive flow at the same size)
        self.flow = zuko.flows.NSF(features=8, context=context + self.extra_context,
                                   transforms=transforms, hidden_features=(hidden, hidden),
                                   passes=passes)

    def loss(self, x: Any, obs: Any, mask: Any, ends: Any, s: Any = None) -> Any:
        """Mean negative log-likelihood [nats] (``s``, the progress, unused)."""
        return -self.flow(self.encoder(obs, mask, ends)).log_prob(x).mean()

    def sample(self, n: int, obs: Any, mask: Any, ends: Any) -> Any:
        """``n`` configurations ``(n, 8)`` for one scene (``obs (1, Q, 3)``, ...)."""
        return self.flow(self.encoder(obs, mask, ends)).sample((n,))[:, 0]


class RouteFlow(SceneFlow):
    """A conditional neural spline flow of the configuration ``(B, 8)`` (normalised) at
    progress ``s (B,)`` along a plan (the progress appended to the scene's context);
    :meth:`sample` draws whole routes."""

    kind = "route"
    extra_context = 1

    def _context(self, obs: Any, mask: Any, ends: Any, s: Any) -> Any:
        """Scene context of every row ``(B, context)`` with its progress appended."""
        c = self.encoder(obs, mask, ends)
        return _torch().cat([c.expand(len(s), -1), s[:, None].to(c.dtype)], dim=1)

    def loss(self, x: Any, obs: Any, mask: Any, ends: Any, s: Any = None) -> Any:
        """Mean negative log-likelihood [nats] of ``x`` at progress ``s``."""
        if s is None:
            raise ValueError("RouteFlow.loss: the progress s of every row is needed")
        return -self.flow(self._context(obs, mask, ends, s)).log_prob(x).mean()

    def sample(self, n: int, obs: Any, mask: Any, ends: Any) -> Any:
        """``n`` configurations ``(n, 8)`` for one scene (``obs (1, Q, 3)``, ...): routes of
        :data:`ROUTE_POINTS` progresses from 0 to 1, one base noise per route, in order
        (the last route cut short when ``n`` is not a multiple)."""
        torch = _torch()
        routes = -(-int(n) // ROUTE_POINTS)
        s = torch.linspace(0.0, 1.0, ROUTE_POINTS).repeat(routes)
        z = torch.randn(routes, 1, 8).expand(routes, ROUTE_POINTS, 8).reshape(-1, 8)
        c = self._context(obs, mask, ends, s)
        return self.flow(c).transform.inv(z)[: int(n)]


class SceneCVAE(_module_base()):  # type: ignore[misc]
    """A conditional VAE of configurations ``(B, 8)`` on the same scene encoder."""

    kind = "cvae"

    def __init__(self, hidden: int = 128, context: int = 64, latent: int = 4,
                 beta: float = 1e-3) -> None:
        super().__init__()
        self.config = {"hidden": hidden, "context": context, "latent": latent, "beta": beta}
        self.latent, self.beta = latent, beta
        self.encoder = SceneEncoder(64, context)
        self.q = _mlp(8 + context, 2 * latent, hidden)
        self.p = _mlp(latent + context, 8, hidden)

    def loss(self, x: Any, obs: Any, mask: Any, ends: Any, s: Any = None) -> Any:
        """Reconstruction MSE plus ``beta`` times the KL divergence to ``N(0, I)`` (``s``,
        the progress, unused)."""
        torch = _torch()
        c = self.encoder(obs, mask, ends)
        mu, logvar = self.q(torch.cat([x, c], dim=1)).chunk(2, dim=1)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        recon = self.p(torch.cat([z, c], dim=1))
        kl = -0.5 * torch.mean(torch.sum(1 + logvar - mu**2 - logvar.exp(), dim=1))
        return torch.mean((recon - x) ** 2) + self.beta * kl

    def sample(self, n: int, obs: Any, mask: Any, ends: Any) -> Any:
        torch = _torch()
        c = self.encoder(obs, mask, ends).expand(n, -1)
        return self.p(torch.cat([torch.randn(n, self.latent), c], dim=1))


def make_model(kind: str, **config: Any) -> Any:
    """A fresh :class:`SceneFlow` (``"flow"``), :class:`SceneCVAE` (``"cvae"``) or
    :class:`RouteFlow` (``"route"``)."""
    if kind == "flow":
        return SceneFlow(**config)
    if kind == "cvae":
        return SceneCVAE(**config)
    if kind == "route":
        return RouteFlow(**config)
    raise ValueError(f"model kind {kind!r}: expected one of {', '.join(MODELS)}")


def save_model(model: Any, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
    """Write ``model`` (kind, config, weights, ``meta``) atomically to ``path``."""
    from mcdpr_gym.io import atomic_target

    path = Path(path)
    with atomic_target(path) as tmp:
        _torch().save({"kind": model.kind, "config": model.config,
                       "state": model.state_dict(), "meta": meta or {}}, tmp)
    return path


def load_model(path: str | Path) -> Any:
    """The model saved at ``path`` (eval mode); ``ValueError`` naming the file otherwise."""
    torch = _torch()
    try:
        doc = torch.load(path, weights_only=True)
        model = make_model(doc["kind"], **doc["config"])
        model.load_state_dict(doc["state"])
    except (OSError, EOFError, KeyError, TypeError, RuntimeError, ValueError,
            pickle.UnpicklingError) as exc:
        first = (str(exc).strip().splitlines() or [""])[0]  # torch's can run to many lines
        raise ValueError(f"{path}: not a learned-sampler model ({type(exc).__name__}: "
                         f"{first})") from None
    model.meta = doc.get("meta", {})
    return model.eval()


# -- training ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Dataset:
    """The tensors of :mod:`agents.sampler_data`'s ``dataset.npz``, one row per configuration
    (``scene[i]``: its scene's index)."""

    x: np.ndarray  # (N, 8) normalised configurations
    s: np.ndarray  # (N,) float32 progress along its path [-]: eq. 15 length share travelled
    scene: np.ndarray  # (N,) int64
    obs: np.ndarray  # (S, Q, 3)
    ends: np.ndarray  # (S, 16)
    seeds: np.ndarray  # (S,)
    offsets: np.ndarray  # (S + 1,)


def load_dataset(path: str | Path) -> Dataset:
    """Read ``dataset.npz`` into normalised arrays."""
    with np.load(path) as z:
        M, off, seeds = z["M"].astype(float), z["offsets"], z["seeds"]
        obstacles, starts, goals, arenas = z["obstacles"], z["starts"], z["goals"], z["arenas"]
    S = len(seeds)
    scene = np.repeat(np.arange(S), np.diff(off))
    lo, size = arenas[:, :2].astype(float), (arenas[:, 2:] - arenas[:, :2]).astype(float)
    x = ((M - lo[scene, None, :]) / size[scene, None, :]).reshape(len(M), 8)
    views = [scene_arrays(obstacles[s], starts[s], goals[s], arenas[s]) for s in range(S)]
    return Dataset(x.astype(np.float32), path_progress(M, off).astype(np.float32), scene,
                   np.stack([v[0] for v in views]), np.stack([v[1] for v in views]), seeds, off)


def path_progress(M: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Per configuration of the paths ``M (N, 4, 2)`` [m] (path ``k`` is rows
    ``offsets[k]:offsets[k+1]``): the share [-] of its path's eq. 15 length (summed base
    distances) travelled up to it, 0 at the start and 1 at the goal (0 for a path that does
    not move)."""
    out = np.zeros(len(M))
    for a, b in itertools.pairwise(offsets):
        if b - a < 2:
            continue
        run = np.cumsum(np.r_[0.0, np.sum(np.linalg.norm(np.diff(M[a:b], axis=0), axis=-1),
                                          axis=-1)])
        if run[-1] > 0:
            out[a:b] = run / run[-1]
    return out


def split(data: Dataset, val_share: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Scene indices of the training and validation splits (by scene, never by row)."""
    order = np.random.default_rng(seed).permutation(len(data.seeds))
    n_val = max(1, round(val_share * len(order)))
    return np.sort(order[n_val:]), np.sort(order[:n_val])


def _batch(data: Dataset, rows: np.ndarray) -> tuple[Any, Any, Any, Any, Any]:
    torch = _torch()
    s = data.scene[rows]
    obs = torch.as_tensor(data.obs[s])
    return (torch.as_tensor(data.x[rows]), obs, torch.ones(obs.shape[:2], dtype=torch.bool),
            torch.as_tensor(data.ends[s]), torch.as_tensor(data.s[rows]))


def _epoch_rows(data: Dataset, scenes: np.ndarray, per_scene: int | None,
                rng: np.random.Generator) -> np.ndarray:
    """Rows of one epoch, shuffled: every row of ``scenes``, or ``per_scene`` of each drawn
    anew (paths of a few dozen configurations weigh alike, and an epoch stays short)."""
    if per_scene is None:
        return rng.permutation(np.flatnonzero(np.isin(data.scene, scenes)))
    lo, n = data.offsets[scenes], np.diff(data.offsets)[scenes]
    pick = lo[:, None] + (rng.uniform(size=(len(scenes), per_scene)) * n[:, None]).astype(int)
    return rng.permutation(pick.ravel())


def train_model(data: Dataset, scenes: np.ndarray, kind: str = "flow", epochs: int = 20,
                batch_size: int = 512, lr: float = 1e-3, seed: int = 0,
                per_scene: int | None = None, progress: bool = False, **config: Any
                ) -> tuple[Any, list[float]]:
    """Fit a model of ``kind`` to the rows of ``scenes`` (all of them, or ``per_scene`` drawn
    per scene every epoch); the mean loss per epoch."""
    torch = _torch()
    torch.manual_seed(seed)
    model = make_model(kind, **config)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    scenes = np.asarray(scenes)
    if not len(scenes) or not np.isin(data.scene, scenes).any():
        raise ValueError("train_model: no training rows")
    rng = np.random.default_rng(seed)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, epochs))
    losses = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=epochs, desc=f"train {kind}", unit="epoch")
    model.train()
    for _ in range(epochs):
        order = _epoch_rows(data, scenes, per_scene, rng)
        total = 0.0
        for k in range(0, len(order), batch_size):
            loss = model.loss(*_batch(data, order[k: k + batch_size]))
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(order[k: k + batch_size])
        sched.step()
        losses.append(total / len(order))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{losses[-1]:.4f}")
    if bar is not None:
        bar.close()
    return model.eval(), losses


def draw(model: Any, obs: np.ndarray, ends: np.ndarray, n: int, seed: int) -> np.ndarray:
    """``n`` normalised configurations ``(n, 8)`` for one scene (``obs (Q, 3)``, ``ends (16,)``),
    reproducible per ``seed``."""
    torch = _torch()
    torch.manual_seed(int(seed))
    with torch.no_grad():
        o = torch.as_tensor(np.ascontiguousarray(obs, dtype=np.float32))[None]
        out = model.sample(int(n), o, torch.ones(o.shape[:2], dtype=torch.bool),
                           torch.as_tensor(np.ascontiguousarray(ends, dtype=np.float32))[None])
    return out.numpy().astype(float)


# -- use in the planner -----------------------------------------------------------------------

def coverage(path: np.ndarray, pool: np.ndarray) -> np.ndarray:
    """Per configuration of ``path (V, 4, 2)`` [m]: the RMS distance over the four bases [m] to
    the nearest configuration of ``pool (P, 4, 2)`` (``inf`` for an empty pool)."""
    if not len(pool):
        return np.full(len(path), np.inf)
    d = np.sqrt(np.mean(np.sum((path[:, None] - pool[None]) ** 2, axis=-1), axis=-1))
    return d.min(axis=1)


def learned_pool(model: Any, checker: Any, n: int = POOL, seed: int = 0
                 ) -> tuple[np.ndarray, dict[str, float]]:
    """The pool of valid proposals for ``checker``'s scenario: ``n`` draws mapped to metres and
    clipped to the base workspace, those breaking eq. 2, eq. 3 or the arena rejected by the
    compiled checker (each draw counted as a collision check). Returns the pool ``(P, 4, 2)``
    [m] and ``{"drawn", "kept", "inference_s"}``."""
    from planners.visibility import reject_invalid

    scn = checker.scenario
    t0 = time.process_time()
    obs, ends = scenario_arrays(scn)
    raw = draw(model, obs, ends, n, seed)
    lo, size = _scale(scn.arena)
    M = np.clip(lo + raw.reshape(n, 4, 2) * size, checker.lower, checker.upper)
    pool = reject_invalid(checker, M)
    return pool, {"drawn": float(n), "kept": float(len(pool)),
                  "inference_s": time.process_time() - t0}


WALK_ROUTES = 4  # routes a RouteFlow draws for a route walk [-]


def learned_routes(model: Any, checker: Any, routes: int = WALK_ROUTES, seed: int = 0
                   ) -> tuple[list[np.ndarray], dict[str, float]]:
    """``routes`` whole routes of a :class:`RouteFlow` for ``checker``'s scenario, to be walked
    into the tree (:meth:`planners.rrt.BaseRRT.walk`): one batched draw of
    ``routes × ROUTE_POINTS`` configurations, mapped to metres and clipped to the base
    workspace; the points that break eq. 2, eq. 3 or the arena are dropped by the compiled
    checker (each point counted as a collision check), the rest keep their order. Returns the
    routes ``[(N_r, 4, 2)]`` [m] (a route with no valid point is empty: the walk skips it) and
    ``{"drawn", "kept", "inference_s"}``. ``ValueError`` for a model that draws no routes or
    ``routes < 1``."""
    from planners.visibility import invalid_flags

    if isinstance(routes, bool) or not isinstance(routes, (int, np.integer)) or routes < 1:
        raise ValueError(f"learned_routes: routes must be an integer >= 1, got {routes!r}")
    routes = int(routes)
    if getattr(model, "kind", None) != "route":
        raise ValueError(f"learned_routes: a route model is needed (kind 'route'), got "
                         f"{getattr(model, 'kind', type(model).__name__)!r}")
    scn = checker.scenario
    t0 = time.process_time()
    obs, ends = scenario_arrays(scn)
    n = routes * ROUTE_POINTS
    raw = draw(model, obs, ends, n, seed)
    lo, size = _scale(scn.arena)
    M = np.clip(lo + raw.reshape(n, 4, 2) * size, checker.lower, checker.upper)
    keep = ~invalid_flags(checker, M).reshape(routes, ROUTE_POINTS)
    out = [r[k] for r, k in zip(M.reshape(routes, ROUTE_POINTS, 4, 2), keep, strict=True)]
    return out, {"drawn": float(n), "kept": float(keep.sum()),
                 "inference_s": time.process_time() - t0}


def learned_sampler(model: Any, checker: Any, lam: float, n: int = POOL, seed: int = 0) -> Any:
    """A :class:`planners.samplers.MixtureSampler` of the model's pool at ``lam`` (with
    ``lam = 0`` the model is not run: the adaptive planner, byte for byte)."""
    from planners.samplers import MixtureSampler

    if lam == 0:
        return MixtureSampler(np.zeros((0, 4, 2)), 0.0, name="learned(λ=0)")
    pool, _ = learned_pool(model, checker, n, seed)
    return MixtureSampler(pool, lam, name=f"learned(λ={lam:g})")
