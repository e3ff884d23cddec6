"""A learned sampling distribution for the bases' RRT (after Ichter, Harrison, Pavone 2018,
"Learning Sampling Distributions for Robot Motion Planning"): a conditional VAE of the base
configurations ``(4, 2)`` of successful expert plans, conditioned on the scenario.

* Condition ``c`` (:func:`condition`): the start and goal positions of the four bases and the
  obstacles ``(x, y, r)`` sorted by x, all divided by the arena's size (scenarios with the
  preset's number of obstacles).
* Data (:func:`plan_samples`): every waypoint of a successful plan, ``x`` = the bases' ``(x, y)``
  over the arena's size.
* :class:`LearnedSampler`: with probability ``λ`` a draw from the decoder (``z ~ N(0, I)``),
  otherwise the adaptive sampler (paper Algorithm 2). The decoder runs once per plan, for a pool
  of :data:`POOL` samples; draws pick from the pool with the planner's generator, so runs are
  reproducible and inference costs one batched forward pass. ``λ = 0`` never touches the
  generator more than the adaptive sampler does: the plan is the plain planner's, byte for byte.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mcdpr_gym.scenario import Scenario
from planners.samplers import AdaptiveSampler, SamplingContext

POOL = 512  # decoder samples drawn per plan [-]
LATENT = 4  # latent dimension [-]
# KL weight [-]. The reconstruction MSE of arena-normalised coordinates is ~0.02 at the start
# of training, so a weight of 0.05 (our first choice) made one nat of KL cost more than any
# reconstruction gain: the posterior collapsed (encoder mean 0 for every sample) and the decoder
# drew the plan's mean configuration, inside an obstacle on most scenarios. 1e-3 keeps the
# latent in use (chosen on training scenarios with scripts/check_learned_sampler.py).
BETA = 1e-3


def _scale(scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(scn.arena[:2], dtype=float)
    return lo, np.asarray(scn.arena[2:], dtype=float) - lo


def condition(scn: Scenario) -> np.ndarray:
    """The condition vector (float32) of a scenario: start and goal of each base, then the
    obstacles ``(x, y, r)`` sorted by x, normalised by the arena."""
    lo, size = _scale(scn)
    obs = np.asarray(scn.obstacles, dtype=float)
    obs = obs[np.argsort(obs[:, 0])]
    parts = [((np.asarray(scn.bases_start)[:, :2] - lo) / size).ravel(),
             ((np.asarray(scn.bases_goal) - lo) / size).ravel(),
             ((obs[:, :2] - lo) / size).ravel(), obs[:, 2] / size.min()]
    return np.concatenate(parts).astype(np.float32)


def plan_samples(plan: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(x (Q, 8), c (Q, C))`` of a successful plan's waypoints."""
    scn = plan.scenario
    lo, size = _scale(scn)
    xy = (np.asarray(plan.waypoints["bases"])[..., :2] - lo) / size
    c = condition(scn)
    return xy.reshape(len(xy), 8).astype(np.float32), np.tile(c, (len(xy), 1))


def _mlp(n_in: int, n_out: int, hidden: int) -> Any:
    import torch.nn as nn

    return nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                         nn.ReLU(), nn.Linear(hidden, n_out))


class CVAE:
    """Encoder ``q(z | x, c)`` and decoder ``p(x | z, c)``, both two-layer MLPs (torch)."""

    def __init__(self, cond_dim: int, hidden: int = 128, latent: int = LATENT) -> None:
        self.cond_dim, self.hidden, self.latent = cond_dim, hidden, latent
        self.encoder = _mlp(8 + cond_dim, 2 * latent, hidden)
        self.decoder = _mlp(latent + cond_dim, 8, hidden)

    def loss(self, x: Any, c: Any, beta: float) -> Any:
        """Reconstruction MSE plus ``beta`` times the KL divergence to ``N(0, I)``."""
        import torch

        mu, logvar = self.encoder(torch.cat([x, c], dim=1)).chunk(2, dim=1)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        recon = self.decoder(torch.cat([z, c], dim=1))
        kl = -0.5 * torch.mean(torch.sum(1 + logvar - mu**2 - logvar.exp(), dim=1))
        return torch.mean((recon - x) ** 2) + beta * kl

    def sample(self, c: np.ndarray, n: int, seed: int) -> np.ndarray:
        """``n`` normalised configurations ``(n, 8)`` for condition ``c``."""
        import torch

        g = torch.Generator().manual_seed(int(seed))
        with torch.no_grad():
            z = torch.randn(n, self.latent, generator=g)
            cc = torch.as_tensor(np.tile(c, (n, 1)))
            return self.decoder(torch.cat([z, cc], dim=1)).numpy()

    def save(self, path: str | Path) -> Path:
        import torch

        from mcdpr_gym.io import atomic_target

        path = Path(path)
        with atomic_target(path) as tmp:
            torch.save({"cond_dim": self.cond_dim, "hidden": self.hidden, "latent": self.latent,
                        "encoder": self.encoder.state_dict(),
                        "decoder": self.decoder.state_dict()}, tmp)
        return path

    @classmethod
    def load(cls, path: str | Path) -> CVAE:
        import torch

        doc = torch.load(path, weights_only=True)
        model = cls(doc["cond_dim"], doc["hidden"], doc["latent"])
        model.encoder.load_state_dict(doc["encoder"])
        model.decoder.load_state_dict(doc["decoder"])
        return model


def train_cvae(x: np.ndarray, c: np.ndarray, epochs: int = 200, batch_size: int = 256,
               lr: float = 1e-3, beta: float = BETA, seed: int = 0) -> tuple[CVAE, list[float]]:
    """Fit a :class:`CVAE` to samples ``x (N, 8)`` with conditions ``c (N, C)``; the mean loss
    per epoch. ``beta`` weighs the KL term against the reconstruction MSE of normalised
    coordinates (see :data:`BETA`)."""
    import torch

    if len(x) != len(c) or len(x) == 0:
        raise ValueError(f"x, c: expected the same non-zero length, got {len(x)}, {len(c)}")
    torch.manual_seed(seed)
    model = CVAE(c.shape[1])
    params = list(model.encoder.parameters()) + list(model.decoder.parameters())
    opt = torch.optim.Adam(params, lr=lr)
    rng = np.random.default_rng(seed)
    X, Cc = torch.as_tensor(x), torch.as_tensor(c)
    losses = []
    for _ in range(epochs):
        order = rng.permutation(len(X))
        total = 0.0
        for k in range(0, len(X), batch_size):
            idx = torch.as_tensor(order[k: k + batch_size])
            loss = model.loss(X[idx], Cc[idx], beta)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        losses.append(total / len(X))
    return model, losses


@dataclass
class LearnedSampler:
    """The RRT sampler mixing the CVAE (probability ``lam``) with the adaptive sampler."""

    model: CVAE
    scenario: Scenario
    lam: float = 0.5
    seed: int = 0  # seed of the decoder's pool
    name: str = "learned"
    fallback: AdaptiveSampler = field(default_factory=AdaptiveSampler)
    _pool: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.lam <= 1.0:
            raise ValueError(f"lam = {self.lam!r}: expected a probability in [0, 1]")
        self.name = f"learned(λ={self.lam:g})"

    def pool(self) -> np.ndarray:
        """The decoder's samples for this scenario, ``(POOL, 4, 2)`` [m] (made on first use)."""
        if self._pool is None:
            lo, size = _scale(self.scenario)
            raw = self.model.sample(condition(self.scenario), POOL, self.seed)
            self._pool = (lo + raw.reshape(POOL, 4, 2) * size).astype(float)
        return self._pool

    def sample(self, rng: np.random.Generator, ctx: SamplingContext) -> np.ndarray:
        if self.lam > 0.0 and rng.uniform() < self.lam:
            pick = self.pool()[rng.integers(POOL)]
            return np.clip(pick, ctx.lower, ctx.upper)
        return self.fallback.sample(rng, ctx)


# -- training data on the execution layer ---------------------------------------------------

@dataclass(frozen=True)
class PlanTask:
    """One training plan: the adaptive planner on the paper scenario of ``seed``."""

    seed: int
    time_limit: float  # planning budget [s]

    @property
    def spec(self) -> dict[str, Any]:
        """The task's identity in the journal."""
        return {"seed": self.seed, "time_limit": self.time_limit}


def run_plan_task(task: PlanTask) -> dict[str, Any]:
    """A worker's task: plan one scenario; the row and, for a successful plan, its samples."""
    from mcdpr_gym.scenario import scenario_from_seed
    from planners.collaborative import plan_scenario

    plan = plan_scenario(scenario_from_seed(task.seed), seed=task.seed,
                         time_limit=task.time_limit)
    row: dict[str, Any] = {"seed": task.seed, "success": bool(plan.success), "error": ""}
    if plan.success:
        x, c = plan_samples(plan)
        row["arrays"] = {"x": x, "c": c}
    return row


def collect_plan_samples(seeds: list[int], work_dir: str | Path, time_limit: float = 10.0,
                         progress: bool = True, **execution: Any
                         ) -> tuple[np.ndarray, np.ndarray, int]:
    """The CVAE's training data from adaptive plans of ``seeds``: ``(x, c, successful plans)``.
    Plans run on the execution layer (``execution``: the backend arguments of
    :func:`mcdpr_gym.execution.run_tasks`); each successful plan's samples are saved as
    ``WORK/plans/SEED-DIGEST.npz`` (the digest of the task's spec) and every run recorded in
    ``WORK/plans.jsonl``, so a second call with the same ``work_dir`` plans nothing again."""
    from mcdpr_gym.execution import run_journaled, spec_digest
    from mcdpr_gym.io import write_npz_atomic

    work = Path(work_dir)
    tasks = [PlanTask(int(s), float(time_limit)) for s in seeds]
    files = [work / "plans" / f"{t.seed}-{spec_digest(t.spec)}.npz" for t in tasks]

    def arrived(i: int, result: dict[str, Any]) -> dict[str, Any]:
        arrays = result.pop("arrays", None)
        if arrays is not None:
            write_npz_atomic(files[i], arrays)
        return result

    rows = run_journaled(run_plan_task, tasks, [t.spec for t in tasks],
                         lambda i, msg: {"seed": tasks[i].seed, "success": False, "error": msg},
                         journal=work / "plans.jsonl", desc="training plans", unit="plan",
                         progress=progress, arrived=arrived, **execution)
    xs, cs = [], []
    for path, r in zip(files, rows, strict=True):
        if r["success"]:
            with np.load(path) as z:
                xs.append(z["x"])
                cs.append(z["c"])
    if not xs:
        raise ValueError(f"seeds {seeds[0]}..{seeds[-1]}: no successful plan to train on")
    return np.concatenate(xs), np.concatenate(cs), len(xs)


@dataclass(frozen=True)
class EvalTask:
    """One held-out run: the planner with the CVAE at ``model_path`` mixed in with ``lam``
    (``lam = 0``: the plain adaptive planner) on the paper scenario of ``seed``."""

    seed: int
    lam: float
    model_path: str  # read by the worker: a path every worker can open
    time_limit: float  # planning budget [s]
    model_digest: str = ""  # of the model file (mcdpr_gym.io.file_digest): a new model reruns

    @property
    def spec(self) -> dict[str, Any]:
        """The task's identity in the journal."""
        return {"seed": self.seed, "lam": self.lam, "model": self.model_digest,
                "time_limit": self.time_limit}


@functools.lru_cache(maxsize=2)
def _cached_model(path: str, digest: str) -> CVAE:
    """The CVAE a worker reuses for every run with one model file (``digest`` in the key, so
    that a model saved again at the same path is loaded again)."""
    return CVAE.load(path)


def run_eval_task(task: EvalTask) -> dict[str, Any]:
    """A worker's task: plan one held-out scenario; success, whole-plan CPU time [s] (model
    loading excluded, the decoder's pool included), RRT time [s], base checks and nodes."""
    import time

    from mcdpr_gym.scenario import scenario_from_seed
    from planners.collaborative import plan_scenario

    scn = scenario_from_seed(task.seed)
    sampler = (LearnedSampler(_cached_model(task.model_path, task.model_digest), scn, lam=task.lam)
               if task.lam > 0 else None)
    cpu0 = time.process_time()
    plan = plan_scenario(scn, seed=task.seed, time_limit=task.time_limit, sampler=sampler)
    return {"seed": task.seed, "lam": task.lam, "success": bool(plan.success),
            "cpu_s": time.process_time() - cpu0,
            "rrt_s": float(plan.timing.get("rrt_s", np.nan)),
            "checks": int(plan.stats.get("base_checks", 0) or 0),
            "nodes": int(plan.stats.get("nodes", 0) or 0), "error": ""}
