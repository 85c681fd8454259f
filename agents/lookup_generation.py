"""Regenerate the thesis's bank x brake lookup tables (Appendix B / D) on ridegym's model.

For every cell of the thesis grid (bank 0-50 deg by 10 x brake 0-14 bar by 1) the four passive
coefficients are optimised (:func:`ridegym.agents.optimise.optimise_passive`, 0.2-30 N s/mm) on the
``trail_braking`` scenario with that bank and brake peak (``ridegym.study('bank_brake_grid')``:
random road 2, the brake trailing into the bank, thesis 4.8.9), once with no damper delay and
once with 3 ms (thesis 4.9). The thesis's own cell value (Appendix B / D) is screened as an
extra start point. Every cell is independent of the others, so the result does not depend on
the order the workers finish in.

Outputs, in the Appendix B format (damping in N s/mm) with a commented provenance header that
:func:`ridegym.controllers.lookup.load_lookup_csv` reads: ``ridegym_no_delay.csv`` and
``ridegym_delay_3ms.csv`` in ``--out-dir`` (default ``results/lookup/``); ``--write`` puts them
in ``lookup_tables/`` instead, replacing the tracked tables the controllers load.

The cells go through :func:`ridegym.agents.parallel.parallel_map` (``--backend process`` with
``--workers`` processes by default, ``--backend ray --address HOST:PORT`` on a Ray cluster) with a
tqdm progress bar. Each finished cell is checkpointed by the driver to ``<table>.partial.csv``
(rewritten atomically: temp file + ``os.replace``); a rerun resumes from it without redoing or
losing cells, and the partial file is removed once its table is complete.

    ridegym lookup                                  # both tables, every CPU -> results/lookup/
    ridegym lookup --delay-ms 3 --workers 1
    ridegym lookup --backend ray --address HEAD:6379  # on a Ray cluster (docs/CLUSTER.md)
    ridegym lookup --write                          # update lookup_tables/ridegym_*.csv
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import pandas as pd
from ridegym.agents.optimise import optimise_passive, passive_batch_width, run_provenance
from ridegym.agents.parallel import BACKENDS, parallel_map
from ridegym.lookup_tables import TABLE_DIR

from ridegym.controllers.lookup import (
    REGENERATED_GRID_FILES,
    THESIS_GRID_FILES,
    load_lookup_csv,
    read_table_with_provenance,
)
from ridegym.controllers.passive import N_S_PER_M_PER_N_S_PER_MM, THESIS_DAMPING_COLUMNS
from ridegym.core.field_flags import add_field_flags
from ridegym.core.files import atomic_write_text
from ridegym.envs.episodes import EnvSettings
from ridegym.physics.engine import RideEngine
from ridegym.physics.scenarios import BANK_PEAKS_DEG, BRAKE_PEAKS_BAR, make_scenario

__all__ = ["main", "make_tables", "optimise_cell", "cell_scenario", "read_partial", "DEFAULT_OUT_DIR", "COLUMNS"]

DEFAULT_OUT_DIR = Path("results") / "lookup"

INDEX_COLUMNS = ("front_grip_index", "rear_grip_index", "heave_comfort_index", "pitch_comfort_index",
                 "average_grip_index")
EXTRA_COLUMNS = ("failure", "base_index", "evaluations", "time_s")  # base_index: objective at 2.5/3.0
COLUMNS = (("source_table", "road", "bank_angle_deg", "brake_pressure_bar", "delay_ms") + THESIS_DAMPING_COLUMNS
           + INDEX_COLUMNS + EXTRA_COLUMNS)
# settings that must match for a partial file to be resumed
RESUME_KEYS = ("objective", "physics_hz", "duration_s", "seed", "damper_delay_ms", "delay_model", "scenario")
TABLE_DELAY_MODEL = "thesis"  # the delay model of the tables made for a non-zero delay

_ENGINES: dict[tuple[float, float], RideEngine] = {}


def cell_scenario(bank_deg: float, brake_bar: float, duration_s: float | None):
    """The trail-braking scenario of one grid cell (as ``study('bank_brake_grid')`` builds it)."""
    overrides = {} if duration_s is None else {"duration_s": duration_s}
    return make_scenario("trail_braking", bank_peak_deg=bank_deg, brake_peak_bar=brake_bar,
                         name=f"bank_{bank_deg:g}deg_brake_{brake_bar:g}bar", **overrides)


def optimise_cell(job: dict) -> dict:
    """Worker: optimise one cell; one reusable engine per (delay, physics rate) and process."""
    delay_ms = job["delay_ms"]
    key = (delay_ms, job["physics_hz"])  # a forked worker inherits its parent's engines: key on every setting
    engine = _ENGINES.get(key)
    if engine is None:
        # a table for a non-zero delay is the thesis's kind (Appendix D): made under its delay model;
        # under the command model a constant damping's optimum is the no-delay table's
        engine = RideEngine(passive_batch_width(), physics_hz=job["physics_hz"], control_hz=job["physics_hz"],
                            damper_delay_s=delay_ms / 1e3, delay_model=TABLE_DELAY_MODEL)
        _ENGINES[key] = engine
    scenario = cell_scenario(job["bank_angle_deg"], job["brake_pressure_bar"], job["duration_s"])
    result = optimise_passive(scenario, job["objective"], engine=engine, seed=job["seed"],
                              starts_n_s_per_m=job["starts"])
    m = result.metrics
    return {
        "source_table": "ridegym",
        "road": job["road"],
        "bank_angle_deg": job["bank_angle_deg"],
        "brake_pressure_bar": job["brake_pressure_bar"],
        "delay_ms": delay_ms,
        **{c: round(float(v) / N_S_PER_M_PER_N_S_PER_MM, 6)
           for c, v in zip(THESIS_DAMPING_COLUMNS, result.damping_n_s_per_m, strict=True)},
        **{c: round(float(m[c]), 6) for c in INDEX_COLUMNS},
        "failure": m["failure"],
        "base_index": round(result.base_index, 6),
        "evaluations": result.evaluations,
        "time_s": round(result.time_s, 3),
    }


def _header(provenance: dict) -> str:
    lines = ["# ridegym regenerated lookup table, Appendix B format (damping in N s/mm); "
             "provenance as '# key: JSON' lines"]
    lines += [f"# {key}: {json.dumps(value)}" for key, value in provenance.items()]
    return "\n".join(lines) + "\n"


def _table_text(rows: list[dict], provenance: dict) -> str:
    frame = pd.DataFrame(rows, columns=list(COLUMNS)).sort_values(["bank_angle_deg", "brake_pressure_bar"])
    return _header(provenance) + frame.to_csv(index=False)


def read_partial(path: Path, settings: dict) -> list[dict]:
    """Finished cells of a partial file (empty if none); ValueError if its settings differ."""
    if not path.is_file():
        return []
    frame, saved = read_table_with_provenance(path)
    for key in RESUME_KEYS:
        if saved.get(key) != settings.get(key):
            raise ValueError(f"{path} was made with {key}={saved.get(key)!r}, not {settings.get(key)!r}: "
                             "delete it or rerun with the same settings")
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"{path} is missing column(s) {missing}: delete it to start this table afresh")
    frame["failure"] = ["" if pd.isna(v) else str(v) for v in frame["failure"]]
    return frame[list(COLUMNS)].to_dict("records")


def make_tables(delays_ms: list[float], banks_deg: list[float], brakes_bar: list[float], objective: str,
                physics_hz: float, duration_s: float | None, seed: int, workers: int | None, out_dir: Path,
                file_names: dict[float, str] | None = None, progress: bool = True, backend: str = "process",
                address: str | None = None) -> dict[float, Path]:
    """Optimise every cell of every table, checkpointing; return the finished table paths.

    The cells run through :func:`ridegym.agents.parallel.parallel_map` (``backend``, ``workers``,
    ``address``); the driver writes each finished cell to the partial file as it arrives.
    """
    names = file_names or {d: REGENERATED_GRID_FILES[int(d)] for d in delays_ms}
    road = make_scenario("trail_braking")
    road_label = f"iso8608_{road.road_class}_seed{road.road_seed}"
    t0 = time.perf_counter()
    state: dict[float, dict] = {}
    jobs = []
    for delay_ms in delays_ms:
        thesis_file = THESIS_GRID_FILES.get(int(delay_ms)) if float(delay_ms).is_integer() else None
        thesis = load_lookup_csv(TABLE_DIR / thesis_file) if thesis_file else None
        settings = {
            "scenario": "trail_braking (ridegym.study('bank_brake_grid'))",
            "objective": objective,
            "physics_hz": physics_hz,
            "damper_delay_ms": delay_ms,
            "delay_model": TABLE_DELAY_MODEL if delay_ms else "none",
            "duration_s": duration_s if duration_s is not None else road.duration_s,
            "seed": seed,
        }
        final = out_dir / names[delay_ms]
        partial = final.with_name(final.stem + ".partial.csv")
        done = read_partial(partial, settings)
        done_keys = {(float(r["bank_angle_deg"]), float(r["brake_pressure_bar"])) for r in done}
        state[delay_ms] = {"rows": done, "settings": settings, "final": final, "partial": partial}
        for b in banks_deg:
            for p in brakes_bar:
                if (float(b), float(p)) in done_keys:
                    continue
                starts = None if thesis is None else [thesis.damping_at(b, p).tolist()]
                jobs.append({"delay_ms": delay_ms, "bank_angle_deg": float(b), "brake_pressure_bar": float(p),
                             "objective": objective, "physics_hz": physics_hz, "duration_s": duration_s,
                             "seed": seed, "starts": starts, "road": road_label})
    n_cells = len(banks_deg) * len(brakes_bar)
    skipped = sum(len(s["rows"]) for s in state.values())
    if skipped:
        print(f"resuming: {skipped} cell(s) already done, {len(jobs)} to go", flush=True)

    def provenance(delay_ms: float, complete: bool) -> dict:
        s = state[delay_ms]
        return run_provenance(
            **s["settings"],
            grid={"bank_angles_deg": list(map(float, banks_deg)), "brake_pressures_bar": list(map(float, brakes_bar))},
            road=road_label,
            seeds={"optimiser_sobol_seed": seed, "road_seed": int(road.road_seed)},
            optimiser="ridegym.agents.optimise.optimise_passive: Sobol screening (base + thesis cell + 8 points) "
                      "then L-BFGS-B in log damping, bounds 0.2-30 N s/mm",
            cells_done=len(s["rows"]), cells_total=n_cells, complete=complete,
            cell_time_s_sum=round(sum(float(r["time_s"]) for r in s["rows"]), 1),
            workers=workers,
            backend=backend,
        )

    def record(row: dict) -> None:
        s = state[row["delay_ms"]]
        s["rows"].append(row)
        complete = len(s["rows"]) == n_cells
        atomic_write_text(s["partial"], _table_text(s["rows"], provenance(row["delay_ms"], False)))
        if complete:
            atomic_write_text(s["final"], _table_text(s["rows"], provenance(row["delay_ms"], True)
                                                  | {"grid_wall_time_s": round(time.perf_counter() - t0, 1)}))
            s["partial"].unlink()

    for _, row in parallel_map(optimise_cell, jobs, backend=backend, workers=workers, address=address,
                               progress=progress, desc="cells"):
        record(row)
    for delay_ms, s in state.items():  # tables whose cells were all done before this run
        if len(s["rows"]) == n_cells and not s["final"].is_file():
            atomic_write_text(s["final"], _table_text(s["rows"], provenance(delay_ms, True)))
            s["partial"].unlink(missing_ok=True)
    print(f"grid: {len(jobs)} cell optimisations in {time.perf_counter() - t0:.1f} s on {workers or 'all offered'} worker(s) "
          f"({backend})")
    return {d: s["final"] for d, s in state.items()}


def main(argv: list[str] | None = None) -> int:
    """``ridegym lookup``: regenerate the bank x brake tables; 0 on success."""
    parser = argparse.ArgumentParser(prog="ridegym lookup", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--delay-ms", type=float, nargs="+", default=[0.0, 3.0], choices=[0.0, 3.0],
                        help="damper delays to make a table for [ms] (under the thesis's delay model)")
    add_field_flags(parser, EnvSettings, names=("objective", "physics_hz"), helps={"objective": "grip the optimum maximises"})
    parser.add_argument("--seed", type=int, default=0, help="seed of the optimiser")
    parser.add_argument("--bank-angles-deg", type=float, nargs="+", default=list(BANK_PEAKS_DEG),
                        help="bank angles of the grid [deg] (a reduced grid for a quick look; the thesis's 0-50 deg)")
    parser.add_argument("--brake-pressures-bar", type=float, nargs="+", default=list(BRAKE_PEAKS_BAR),
                        help="brake pressures of the grid [bar] (a reduced grid; the thesis's 0-14 bar)")

    parser.add_argument("--backend", default="process", choices=BACKENDS, help="ridegym.agents.parallel backend")
    parser.add_argument("--address", default=None,
                        help="Ray only: your head's HOST:PORT (or ray://HOST:PORT); default: a private local Ray")
    parser.add_argument("--workers", type=int, default=None,
                        help="processes (process backend) or Ray tasks in flight (default: this machine's CPUs; "
                             "on Ray, the cluster's)")
    out = parser.add_mutually_exclusive_group()
    out.add_argument("--out-dir", type=Path, default=DEFAULT_OUT_DIR, help="output folder of the tables")
    out.add_argument("--write", action="store_true", help=f"write into {TABLE_DIR} (the tracked tables)")
    args = parser.parse_args(argv)
    out_dir = TABLE_DIR if args.write else args.out_dir
    try:
        paths = make_tables(args.delay_ms, args.bank_angles_deg, args.brake_pressures_bar, args.objective,
                            args.physics_hz, None, args.seed, args.workers, out_dir, backend=args.backend,
                            address=args.address)
    except ValueError as exc:
        parser.exit(2, f"ridegym lookup: {exc}\n")
    for delay_ms, path in paths.items():
        grid = load_lookup_csv(path)
        print(f"{path} ({delay_ms:g} ms): {grid.bank_angles_deg.size} x {grid.brake_pressures_bar.size} cells")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
