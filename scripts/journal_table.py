"""Table 2 of a batch still running (or stopped): the seeds of its ``runs.jsonl`` journal on
which every planner has finished, with the ratios of the first planner against the others.

    python scripts/journal_table.py results/table2-200/runs.jsonl
"""

from __future__ import annotations

import json
import os
from collections import Counter

from mcdpr_gym.cli import script_parser
from planners import batch


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("journal", help="a batch's runs.jsonl")
    args = ap.parse_args()
    from mcdpr_gym.execution import Journal

    if not os.path.isfile(args.journal):
        ap.error(f"{args.journal}: expected a batch's runs.jsonl file")
    book = Journal(args.journal)
    rows = batch.read_journal(args.journal)
    if not rows:
        ap.error(f"{args.journal}: no finished runs in it")
    planners = list(dict.fromkeys(r["planner"] for r in rows))
    count = Counter(r["seed"] for r in rows)
    seeds = sorted(s for s, n in count.items() if n == len(planners))
    rows = [r for r in rows if r["seed"] in seeds]
    summaries = batch.summarize(rows, planners)
    ratios = [r for r in batch.pair_ratios(summaries) if r.a == planners[0]]
    limits = {json.loads(key)["time_limit"] for key in book.rows}
    footer = (f"{len(seeds)} scenarios on which all {len(planners)} planners finished (seeds "
              f"{seeds[0]}–{seeds[-1]}), time limit {', '.join(f'{t:g}' for t in limits)} s.")
    common = batch.common_success_ratios(rows, planners[0], planners[1:])
    print(batch.table_markdown(summaries, ratios, footer, common), end="")


if __name__ == "__main__":
    main()
