"""A seeded, bounded fuzz of the command line (issue 18): 1,000 mutations of a valid scenario
file and a valid plan file, each given to ``mcdpr`` in-process. Every outcome must be exit 0, 1
or 2 (2 with one line on stderr naming the file), no exception may escape (it would be a
traceback), and nothing outside the test's temporary folder may be written.

``FUZZ_MUTATIONS`` sets the count (default 1,000, about 10 s).
"""

from __future__ import annotations

import json
import os
import sys
import traceback
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mcdpr_gym.cli import main
from mcdpr_gym.config import get_preset
from mcdpr_gym.plan import Plan
from mcdpr_gym.scenario import headings_towards, scenario_from_seed

N_MUTATIONS = int(os.environ.get("FUZZ_MUTATIONS", "1000"))
N_PLOTS = 6  # plan mutations also drawn by `mcdpr plot` (about a second each)
SEED = 20240518
WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND
ODD_VALUES: list[Any] = ["8.3", "", "x" * 300, True, False, None, 0, -1, 1e308, -1e308, 1e-308,
                         10**400, 2**63, [], {}, [1.0, 2.0], {"a": 1}, [[]], "NaN"]


def _valid_plan() -> dict[str, Any]:
    """A small valid plan: the bases straight from start to goal, the cube above them."""
    preset, scn, q = get_preset(), scenario_from_seed(3), 6
    s = np.linspace(0.0, 1.0, q)[:, None, None]
    xy = (1.0 - s) * scn.bases_start[:, :2] + s * scn.bases_goal
    heading = np.broadcast_to(headings_towards(scn.bases_start[:, :2], scn.bases_goal), (q, 4))
    bases = np.concatenate([xy, heading[..., None]], axis=-1)
    ee = np.column_stack([xy.mean(axis=1), np.full(q, 0.8)])
    t = 0.5 * np.arange(q)
    wp = {"t": t, "bases": bases, "ee": ee, "gamma_k": np.ones(q), "gamma_s": np.ones(q),
          "tensions": np.full((q, 8), 50.0)}
    plan = Plan(planner="adaptive-rrt", scenario=scn, params=preset.to_params(), success=True,
                seed=3, waypoints=wp, trajectory={"t": t, "bases": bases, "ee": ee})
    return plan.to_dict()


def _nodes(doc: Any, path: tuple = ()) -> list[tuple]:
    """Every path (keys and indices) into a JSON document, the root included."""
    out = [path]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _nodes(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:6]):  # a few rows of each array are enough
            out += _nodes(v, (*path, i))
    return out


def _set(doc: Any, path: tuple, value: Any) -> Any:
    if not path:
        return value
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


def _get(doc: Any, path: tuple) -> Any:
    for key in path:
        doc = doc[key]
    return doc


def _mutate(rng: np.random.Generator, doc: dict[str, Any], other: dict[str, Any]) -> bytes:
    """One mutation of ``doc`` as file bytes (``other`` is the other kind of file)."""
    doc = json.loads(json.dumps(doc))
    kind = rng.integers(10)
    paths = _nodes(doc)
    path = paths[rng.integers(len(paths))]
    if kind <= 3:  # a value of another type or size
        value = ODD_VALUES[rng.integers(len(ODD_VALUES))]
        doc = _set(doc, path, json.loads(json.dumps(value)) if value != 10**400 else value)
    elif kind == 4 and path:  # a field or a row removed
        parent = _get(doc, path[:-1])
        del parent[path[-1]]
    elif kind == 5:  # an unknown field, or the other kind of file's content
        if isinstance(_get(doc, path), dict) and rng.random() < 0.5:
            _get(doc, path)["unexpected"] = 1
        else:
            doc = _set(doc, path, json.loads(json.dumps(other)))
    elif kind == 6:  # deep nesting (spliced in as text: json.dumps itself would recurse)
        doc = _set(doc, path, "__DEEP__")
    elif kind == 7:  # a number nudged, scaled or made huge
        value = _get(doc, path)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            doc = _set(doc, path, value * float(rng.choice([-1.0, 1e6, 1e300, 0.0, 1.5])))
        elif isinstance(value, list) and value:
            doc = _set(doc, path, value * int(rng.integers(2, 40)))  # more rows, bounded
    depth = int(rng.choice([50, 5000, 100_000]))
    text = json.dumps(doc, allow_nan=True).replace(
        '"__DEEP__"', "[" * depth + "1.0" + "]" * depth).encode()
    if kind == 8:  # bytes: truncated, one byte changed, or not UTF-8
        cut = int(rng.integers(len(text) + 1))
        choice = rng.integers(3)
        if choice == 0:
            text = text[:cut]
        elif choice == 1:
            text = text[:cut] + bytes([int(rng.integers(256))]) + text[cut + 1:]
        else:
            text = text[:cut] + b"\xff\xfe" + text[cut:]
    elif kind == 9:
        text = [b"", b"null", b"[]", b'"plan"', b"NaN", b"{" * 100_000, b"1e999"][
            int(rng.integers(7))]
    return text


class _WriteAudit:
    """Records writes (opens for writing, renames, removals, new folders) outside ``root``."""

    EVENTS = ("open", "os.rename", "os.replace", "os.remove", "os.rmdir", "os.mkdir",
              "os.symlink", "os.truncate", "os.chmod", "shutil.rmtree", "shutil.move")

    def __init__(self, root: Path) -> None:
        self.root, self.active, self.outside = str(root.resolve()), False, []

    def __call__(self, event: str, args: tuple) -> None:
        if not self.active or event not in self.EVENTS:
            return
        if event == "open":
            path, mode, flags = args
            writing = (isinstance(mode, str) and any(c in mode for c in "wax+")) or \
                (isinstance(flags, int) and flags & WRITE_FLAGS)
            if not writing:
                return
            paths = [path]
        else:
            paths = [a for a in args[:2] if isinstance(a, (str, bytes, os.PathLike))]
        for p in paths:
            if isinstance(p, int):
                continue
            full = os.path.realpath(os.fsdecode(p))
            if not full.startswith(self.root + os.sep) and full != self.root:
                self.outside.append((event, full))


@pytest.fixture(scope="module")
def audit(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    hook = _WriteAudit(root)
    sys.addaudithook(hook)  # cannot be removed; inactive outside this test
    return root, hook


def test_a_thousand_mutated_files_exit_0_1_or_2_and_write_only_the_temp_folder(
        audit, monkeypatch, capsys):
    import matplotlib

    matplotlib.use("Agg")
    import planners.plot  # noqa: F401  (imports and caches before the audit starts)

    root, hook = audit
    monkeypatch.chdir(root)
    scenario_doc, plan_doc = scenario_from_seed(3).to_dict(), _valid_plan()
    rng = np.random.default_rng(SEED)
    outcomes: dict[int, int] = {}
    hook.active = True
    try:
        for k in range(N_MUTATIONS):
            is_plan = k % 2 == 1
            doc, other = (plan_doc, scenario_doc) if is_plan else (scenario_doc, plan_doc)
            path = root / f"m{k}.json"
            path.write_bytes(_mutate(rng, doc, other))
            if is_plan and k // 2 < N_PLOTS:
                # --no-verify: the fuzz's plan cuts through obstacles; the types and numbers
                # are checked still, and the figures drawn
                argv = ["plot", str(path), "--out", str(root / f"fig{k}"), "--no-verify"]
            else:
                argv = ["scenario", "--check", str(path)]
            try:
                rc = main(argv)
            except SystemExit as exc:  # argparse
                rc = int(exc.code or 0)
            except BaseException as exc:  # would be a traceback
                where = traceback.format_exc(limit=-3)
                pytest.fail(f"{' '.join(argv)}: {type(exc).__name__}: {exc}\n{where}\n"
                            f"input: {path.read_bytes()[:300]!r}")
            err = capsys.readouterr().err
            assert rc in (0, 1, 2), (argv, rc, err)
            assert "Traceback" not in err, (argv, err)
            if rc == 2:
                lines = err.strip().splitlines()
                assert len(lines) == 1 and path.name in lines[0], (argv, err)
            outcomes[rc] = outcomes.get(rc, 0) + 1
            path.unlink()
    finally:
        hook.active = False
    assert hook.outside == [], hook.outside[:5]
    assert outcomes.get(2, 0) > N_MUTATIONS // 4  # most mutations break the file
    assert outcomes.get(0, 0) > 0  # and some leave it valid
