"""The learned-controller ablation (agents/ablation.py): every variant's shipped seeds against
the classic laws at every rate, the tables and the bounds, on the benchmark's families,
out-of-distribution scenarios, other bikes and the bound scenarios.

    PYTHONPATH=$PWD .venv/bin/python scripts/ablation.py --markdown docs/ABLATION.md
    PYTHONPATH=$PWD .venv/bin/python scripts/ablation.py --ship-from runs/ablation   # copy trained runs in first

``--ship-from DIR`` copies each finished run ``DIR/<name>/seed<k>`` (card.json present) of a
variant kept under ``agents/policies/ablation/<name>`` there (the policy's files only),
skipping those shipped.
Per-episode rows go to results/ablation.csv, the figures to results/ablation.json.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from ridegym.agents.ablation import (  # noqa: E402
    ABLATION_DIR,
    VARIANTS,
    ablation_jobs,
    family_ratios,
    family_table,
    markdown,
    run_ablation,
    summary,
    variant_folders,
)
from ridegym.agents.provenance import provenance_line  # noqa: E402

from ridegym.controllers.policy_format import ship_policy_folder  # noqa: E402
from ridegym.core.files import atomic_write_bytes, atomic_write_text  # noqa: E402


@dataclass
class Args:
    out_dir: str = "results"
    markdown: str | None = None  # e.g. docs/ABLATION.md
    workers: int = 2
    ship_from: str | None = None
    winner: str = "distilled_bikes"  # the variant whose families are tabulated: the shipped winner (mpc_distilled_*)


HELP = {
    "out_dir": "folder of the per-episode CSV and the figures",
    "markdown": "also write the report to this Markdown file (e.g. docs/ABLATION.md)",
    "workers": "worker processes",
    "ship_from": "first copy the variants' run folders <ship_from>/<variant>/seed*/ into agents/policies/ablation/",
    "winner": "the variant whose families are tabulated",
}


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    pass


def parse_args() -> Args:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=_Formatter)
    for name, value in vars(Args()).items():
        p.add_argument("--" + name.replace("_", "-"), type=type(value) if value is not None else str, default=value,
                       help=HELP[name])
    return Args(**vars(p.parse_args()))


HEADER = """# Learned-controller ablation

Which learned architecture wins, measured rather than guessed: each variant below is 5 seeds of
PPO trained at the 3 ms damper delay under the physical (command) delay model, run beside every
classic semi-active law at 100 Hz, 1 kHz and the physics rate (10 kHz; the laws run inside the
kernel), the regenerated and the thesis's tables, and, on the bound scenarios, the
model-predictive controllers of docs/BOUNDS.md. Made by `scripts/ablation.py --markdown
docs/ABLATION.md` (`agents/ablation.py` says how each figure is taken).

- "best classic" is the best law at its best rate *per family*, chosen after the fact: a
  stricter baseline than any one law.
- Figures are interquartile means over the seeds with 95 % percentile-bootstrap intervals;
  **beats** marks an interval entirely above 1, *loses* one entirely below.
- A failed episode scores 0.
- Columns are `suite / bike`, and the delay configuration where it is not 3 ms command: the
  shipped kinds (`ppo`, `residual`, `distilled`) also run at 0 ms and at 3 ms under the thesis's
  delay model, each with the seeds trained at that configuration, against the baselines there.
- `ood` is `ridegym/envs/suite_files/ood.yaml`: speeds of 6-8 and 50-55 m/s, class D roads, pulsed /
  panic / slow-onset / two-phase brakes, fast steps and drops, 15 s rides.
- Bikes: `knock_hill_2013` is the preset fitted to the thesis's track log (soft forks, caster
  projection, pro-dive); `heavy_rider` adds 40 kg on the springs. The policies were trained on
  the thesis's bike.
"""


def main() -> int:
    args = parse_args()
    if args.ship_from:  # the runs of the variants kept under agents/policies/ablation/<name>/
        for v in VARIANTS:
            if not v.folders.startswith("ablation/"):
                continue
            name = v.folders.split("/")[1]
            for run in sorted((Path(args.ship_from) / name).glob("seed*")):
                dst = ABLATION_DIR / name / run.name
                if (run / "card.json").is_file() and not dst.exists():
                    ship_policy_folder(run, dst)
                    print(f"shipped {run} -> {dst}")
    t0 = time.perf_counter()
    jobs = ablation_jobs()
    df = run_ablation(jobs, workers=args.workers)
    wall = time.perf_counter() - t0
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "ablation.csv", df.to_csv(index=False))
    per = family_ratios(df)
    figures = summary(per)
    atomic_write_bytes(out / "ablation.json", json.dumps(figures, indent=1, default=float).encode())
    cards = {v.key: [json.loads((f / "card.json").read_text()) for f in variant_folders(v)] for v in VARIANTS}
    body = markdown(per, figures, VARIANTS, cards) + "\n" + family_table(per, figures, args.winner)
    print(body)
    print(f"{len(jobs)} jobs, {len(df)} episodes in {wall:.0f} s")
    if args.markdown:
        from ridegym.agents.behaviour_probe import refresh_for

        refresh_for(args.markdown)
        text = (HEADER + "\n" + provenance_line() + "\n\n"
                + f"{len(jobs)} jobs, {len(df)} episodes, {wall:.0f} s of wall time on 2 cores.\n\n" + body)
        atomic_write_text(Path(args.markdown), text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
