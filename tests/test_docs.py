"""docs/model.md's tables must say what the code does."""

from __future__ import annotations

import json
import re
from dataclasses import asdict
from pathlib import Path

from mcdpr_gym.config import get_preset
from mcdpr_gym.model.statics import LEVER_REF

DOC = Path(__file__).resolve().parents[1] / "docs" / "model.md"


def _table_rows(text: str, header: str) -> dict[str, str]:
    section = text.split(header, 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        m = re.match(r"^\| ([a-zA-Z_]+) \| (.+?) \| (.+?) \|", line)
        if m and m.group(1) != "key":
            rows[m.group(1)] = m.group(2)
    return rows


def _same(doc_value: str, code_value) -> bool:
    if doc_value == "cube corners":
        return True
    return json.loads(doc_value) == json.loads(json.dumps(code_value))


def test_parameter_table_matches_the_paper_preset():
    rows = _table_rows(DOC.read_text(), "## Parameters of the `paper` preset")
    params = get_preset("paper").to_params()
    assert set(rows) == set(params)
    for key, value in params.items():
        assert _same(rows[key], value), (key, rows[key], value)


def test_scene_table_matches_the_scene_config():
    rows = _table_rows(DOC.read_text(), "## Scene of the `paper` preset")
    scene = asdict(get_preset("paper").scene)
    assert set(rows) == set(scene)
    for key, value in scene.items():
        assert _same(rows[key], value), (key, rows[key], value)


def test_lever_reference_is_documented():
    assert f"m_Cn ≤ −s · {LEVER_REF:g} m" in DOC.read_text()


ENV_DOC = Path(__file__).resolve().parents[1] / "docs" / "env.md"


def test_env_settings_and_reward_weights_match_the_code():
    from mcdpr_gym.envs.core import REWARD_TERMS, EnvConfig

    text = ENV_DOC.read_text()
    cfg = EnvConfig()
    rows = _table_rows(text, "## Settings")
    assert set(rows) == {f for f in asdict(cfg) if f != "weights"}
    for key, value in rows.items():
        assert float(value) == float(getattr(cfg, key)), key
    weights = {k: v for k, v in _table_rows(text, "## Reward").items() if k != "term"}
    assert list(weights) == list(REWARD_TERMS)
    assert {k: float(v) for k, v in weights.items()} == cfg.weights


ROOT = Path(__file__).resolve().parents[1]
# A design note outside the repository, and the folder beside the checkout that held it: a reader
# of the repository has neither, so nothing may send them there (docs/ holds what the code uses).
OUTSIDE = re.compile(r"\bSPEC\b|\.\./shared|shared/reference")
# Files of work in progress elsewhere, to be changed by their owners (issue 18, item 20):
PENDING: set[str] = set()


def _citing_outside() -> list[str]:
    files = [p for d in ("mcdpr_gym", "planners", "agents", "scripts", "tests")
             for p in (ROOT / d).rglob("*.py")]
    files += [*(ROOT / "docs").glob("*.md"), ROOT / "README.md"]
    hits = []
    for path in files:
        rel = path.relative_to(ROOT).as_posix()
        if path == Path(__file__).resolve() or rel in PENDING:
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if OUTSIDE.search(line):
                hits.append(f"{rel}:{n}: {line.strip()}")
    return hits


def test_no_file_cites_a_document_outside_the_repository():
    assert _citing_outside() == []


def test_the_citation_check_sees_a_citation(tmp_path):
    assert OUTSIDE.search("the margins of SPEC §2") and OUTSIDE.search("see ../shared/x")
    assert not OUTSIDE.search("_SPECS: dict = {}")  # a name, not a citation


def test_every_extra_named_in_messages_and_docs_exists():
    """``pip install 'mcdpr-gym[X]'`` in an error message or a doc must name an extra of
    pyproject.toml (``mcdpr plot`` once suggested ``[plot]``, which does not exist)."""
    root = DOC.parents[1]
    section = (root / "pyproject.toml").read_text().split("[project.optional-dependencies]")[1]
    extras = set(re.findall(r"^([a-z]+) = \[", section.split("\n[", 1)[0], re.M))
    assert {"learn", "ray", "video"} <= extras
    files = [root / "README.md", *(root / "docs").glob("*.md"),
             *(p for d in ("mcdpr_gym", "planners", "agents", "scripts")
               for p in (root / d).rglob("*.py"))]
    named = {(f.name, x) for f in files
             for group in re.findall(r"mcdpr-gym\[([a-z,]+)\]", f.read_text(encoding="utf-8"))
             for x in group.split(",")}
    assert {(f, x) for f, x in named if x not in extras} == set()


def test_the_readme_work_budget_example_finds_a_plan():
    """README's ``mcdpr plan --seed S --max-iterations N`` gives the same plan on any machine,
    so it must be one that is found (5000 iterations no longer were for seed 7)."""
    from mcdpr_gym.scenario import scenario_from_seed
    from planners.collaborative import plan_scenario

    readme = (DOC.parents[1] / "README.md").read_text(encoding="utf-8")
    m = re.search(r"mcdpr plan --seed (\d+) --max-iterations (\d+) --time-limit (\d+)", readme)
    assert m, "the README's work-budget example"
    seed, budget, limit = map(int, m.groups())
    plan = plan_scenario(scenario_from_seed(seed), seed=seed, time_limit=limit,
                         max_iterations=budget)
    assert plan.success, plan.message


def test_the_readme_robust_margins_example_finds_a_plan():
    """README's ``mcdpr plan --seed S --tip-margin T --clearance C``: with 25 N·m no base path
    of seed 7 exists (the RRT's 200000 iterations, on every machine)."""
    from mcdpr_gym.scenario import scenario_from_seed
    from planners.collaborative import PlanOptions, plan_scenario

    readme = (DOC.parents[1] / "README.md").read_text(encoding="utf-8")
    m = re.search(r"mcdpr plan --seed (\d+) --tip-margin ([\d.]+) --clearance ([\d.]+)", readme)
    assert m, "the README's robust-margins example"
    seed, tip, clearance = int(m.group(1)), float(m.group(2)), float(m.group(3))
    plan = plan_scenario(scenario_from_seed(seed), seed=seed, time_limit=60.0,
                         options=PlanOptions(tip_margin=tip, clearance=clearance))
    assert plan.success, plan.message
