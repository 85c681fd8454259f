"""Training report of the shipped policies (PPO, residual PPO, distilled MPC): throughput, wall
time until each baseline is passed on the training run's held-out evaluation scenarios, final
scores and their spread.

    python scripts/policy_report.py [--policy-dir agents/policies] [--markdown out.md]

The baselines are scored here on the same fixed held-out scenarios the training callback used
(ridegym.agents.ppo.held_out_scenarios), with the policy's damper delay and control rate.
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from ridegym.agents.benchmark_runs import POLICY_DIR  # noqa: E402
from ridegym.agents.ppo import held_out_scenarios  # noqa: E402
from ridegym.agents.stats import iqm_interval  # noqa: E402

from ridegym.controllers.registry import RunSettings, make_controller  # noqa: E402
from ridegym.core.files import atomic_write_text  # noqa: E402
from ridegym.envs.episodes import EnvSettings  # noqa: E402
from ridegym.envs.evaluation import evaluate_controllers  # noqa: E402
from ridegym.physics.metrics import mean_score  # noqa: E402


@dataclass
class Args:
    policy_dir: str = str(POLICY_DIR)
    markdown: str | None = None


def parse_args() -> Args:
    class Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
        pass

    p = argparse.ArgumentParser(description=__doc__, formatter_class=Formatter)
    p.add_argument("--policy-dir", default=Args.policy_dir, help="folder of the policies to report on")
    p.add_argument("--markdown", default=None, help="also write the tables to this Markdown file")
    return Args(**vars(p.parse_args()))


def baseline_scores(delay_ms: int, delay_model: str, control_hz: float, n_scenarios: int) -> dict[str, float]:
    settings = EnvSettings(damper_delay_s=delay_ms / 1000.0, delay_model=delay_model, control_hz=control_hz)
    scenarios = held_out_scenarios(n_scenarios)
    run = RunSettings(damper_delay_ms=delay_ms, control_hz=control_hz, delay_model=delay_model)
    out = {}
    regen = run.regenerated_table_delay_ms
    for name in ("passive_base", f"thesis_lookup_{run.table_delay_ms}ms", f"regenerated_lookup_{regen}ms"):
        instance = make_controller(name, run)
        results = evaluate_controllers(lambda instance=instance: instance, scenarios, settings, name=name)
        out[name] = mean_score(results).mean
    return out


if __name__ == "__main__":
    args = parse_args()
    folders = sorted(p for p in Path(args.policy_dir).glob("*_delay*_seed*") if (p / "card.json").is_file())
    rows, cache = [], {}
    for folder in folders:
        card = json.loads((folder / "card.json").read_text())
        history = json.loads((folder / "eval.json").read_text())["history"]
        delay_ms = int(round(1000 * card["settings"]["damper_delay_s"]))
        model = card["settings"].get("delay_model", "thesis")
        hz = card["settings"]["control_hz"]
        delay = f"{delay_ms} ms" if delay_ms == 0 else f"{delay_ms} ms {model}"
        key = (delay_ms, model, hz)
        if key not in cache:
            cache[key] = baseline_scores(delay_ms, model, hz, 16)
        base = cache[key]
        passed = {}
        for name, score in base.items():
            first = next((h for h in history if h["average_grip_index"] > score), None)
            passed[name] = None if first is None else (first["wall_time_s"], first["timesteps"])
        kind = folder.name.split("_delay")[0]
        rows.append(dict(policy=folder.name, kind=kind, delay=delay, control_hz=hz, timesteps=card["timesteps"],
                         wall_s=card["wall_time_s"], steps_per_s=card["timesteps"] / max(card["wall_time_s"], 1e-9),
                         final=history[-1]["average_grip_index"], passed=passed, base=base))

    lines = ["Each policy's training (from its card and eval.json), scored on the 16 held-out scenarios its training "
             "callback used, against the baselines at the policy's own delay, delay model and control rate (a failed "
             "episode scores 0). For `mpc_distilled` policies the steps are the MPC-labelled samples (all rounds) and "
             "the wall time includes recording them with `mpc_state`.", "",
             "| policy | delay | Hz | steps | wall s | env steps/s | final avg grip (16 held-out) | "
             "vs passive base | vs thesis table | vs regenerated table | passed base at s | passed thesis table at s | "
             "passed regenerated table at s |", "|" + "---|" * 13]
    for r in rows:
        b = r["base"]
        names = list(b)
        cells = [f"{r['final'] / b[n]:.3f}" for n in names]
        when = ["never" if r["passed"][n] is None else f"{r['passed'][n][0]:.0f} ({r['passed'][n][1] // 1000}k steps)"
                for n in names]
        lines.append(f"| {r['policy']} | {r['delay']} | {r['control_hz']:g} | {r['timesteps']} | {r['wall_s']:.0f} | "
                     f"{r['steps_per_s']:.0f} | {r['final']:.4f} | " + " | ".join(cells + when) + " |")
    lines.append("")
    lines.append("Seed-level results: interquartile mean (IQM) of the seeds' final held-out grip, with its 95 % "
                 "bootstrap interval over seeds; the ratio to passive base is the IQM's.")
    lines.append("")
    lines.append("| policies | delay | seeds | final avg grip IQM [95 % CI] | / passive base [95 % CI] | spread (max - min) | "
                 "baselines on the same scenarios |")
    lines.append("|---|---|---|---|---|---|---|")
    for kind, delay in sorted({(r["kind"], r["delay"]) for r in rows}):
        finals = [r["final"] for r in rows if r["delay"] == delay and r["kind"] == kind]
        b = next(r["base"] for r in rows if r["delay"] == delay)
        mid, lo, hi = iqm_interval(finals)
        base = b["passive_base"]
        lines.append(f"| {kind} | {delay} | {len(finals)} | {mid:.4f} [{lo:.4f}, {hi:.4f}] | {mid / base:.3f} "
                     f"[{lo / base:.3f}, {hi / base:.3f}] | {max(finals) - min(finals):.4f} | "
                     + ", ".join(f"{k} {v:.4f}" for k, v in b.items()) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.markdown:
        from ridegym.agents.behaviour_probe import refresh_for
        from ridegym.agents.provenance import provenance_line

        refresh_for(args.markdown)
        atomic_write_text(args.markdown, text + "\n" + provenance_line() + "\n")
