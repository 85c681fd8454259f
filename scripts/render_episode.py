"""Render one episode of ridegym's side view to an animated GIF that plays in real time.

Runs a named scenario (or ``training`` for a sampled one) under a passive controller (the base
damping held: thesis 2.5 / 3.0 N s/mm) or random actions at any control rate, keeping one frame
every ``round(control_hz / fps)`` control steps (:func:`ridegym.envs.render.frame_skip`: 25 frames/s by
default, so a 1 kHz episode draws one frame in 40 steps), and writes the GIF atomically (a
temporary file in the same folder, then ``os.replace``).

Usage: ``python scripts/render_episode.py --scenario road_step --controller passive --out road_step.gif``
(``--png frame.png`` also saves the frame nearest ``--png-time`` seconds for a quick look).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, fields
from pathlib import Path

import gymnasium
import numpy as np
from PIL import Image

import ridegym
from ridegym.core.files import atomic_write
from ridegym.envs.render import VIDEO_FPS, record_episode, write_gif

HELP = {
    "scenario": "a named scenario (ridegym.SCENARIO_NAMES) or 'training' (a sampled one)",
    "controller": "'passive' (the base damping held) or 'random' (uniform random actions)",
    "seed": "seed of the reset (training sampler) and of the random actions",
    "control_hz": "control rate [Hz]; frames are kept every round(control_hz / fps) steps",
    "fps": "frame rate of the GIF the frame skip aims at [frames/s]; it plays in real time",
    "seconds": "simulated seconds to render (0: the whole episode)",
    "width": "frame width [px]",
    "height": "frame height [px]",
    "out": "GIF to write",
    "png": "also write the frame nearest --png-time as a PNG (empty: no PNG)",
    "png_time": "time of the PNG frame [s]",
}


@dataclass
class Args:
    scenario: str = "road_step"
    controller: str = "passive"
    seed: int = 0
    control_hz: float = 100.0
    fps: float = VIDEO_FPS
    seconds: float = 0.0
    width: int = 640
    height: int = 360
    out: str = "episode.gif"
    png: str = ""
    png_time: float = 1.0


def parse_args(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    for f in fields(Args):
        kind = f.type if not isinstance(f.type, str) else {"int": int, "float": float, "str": str}[f.type]
        parser.add_argument("--" + f.name.replace("_", "-"), type=kind, default=f.default, help=HELP[f.name])
    args = Args(**vars(parser.parse_args(argv)))
    if args.controller not in ("passive", "random"):
        parser.error(f"--controller must be 'passive' or 'random', got {args.controller!r}")
    if args.scenario != "training" and args.scenario not in ridegym.SCENARIO_NAMES:
        parser.error(f"--scenario must be 'training' or one of {', '.join(ridegym.SCENARIO_NAMES)}")
    if not (args.fps > 0 and args.control_hz > 0 and args.width >= 16 and args.height >= 16):
        parser.error("--fps and --control-hz must be > 0, --width and --height >= 16")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    env = gymnasium.make(ridegym.ENV_ID, scenario=args.scenario, control_hz=args.control_hz)
    env.reset(seed=args.seed)
    if args.controller == "passive":
        base = ridegym.damping_to_action(np.asarray(env.unwrapped.settings.initial_damping_n_s_per_m))
        act = lambda k: base  # noqa: E731
    else:
        env.action_space.seed(args.seed)
        act = lambda k: env.action_space.sample()  # noqa: E731
    frames, times, fps, info = record_episode(env, act, args.seconds if args.seconds > 0 else None, args.fps,
                                              args.width, args.height)
    env.close()
    out = write_gif(args.out, frames, fps)
    print(f"wrote {out}: {len(frames)} frames of {args.width}x{args.height} at {fps:g} fps (one per "
          f"{round(args.control_hz / fps)} control steps), {times[-1]:.2f} s of "
          f"{info.get('episode_metrics', {}).get('scenario', args.scenario)!r} "
          f"({args.controller} controller, {args.control_hz:g} Hz control)")
    if "episode_metrics" in info:
        m = info["episode_metrics"]
        print(f"  grip index front {m['front_grip_index']:.3f}, rear {m['rear_grip_index']:.3f}, "
              f"average {m['average_grip_index']:.3f}; failure: {info['failure'] or 'none'}")
    if args.png:
        png = Path(args.png)
        nearest = frames[int(np.argmin([abs(t - args.png_time) for t in times]))]
        atomic_write(png, lambda fh: Image.fromarray(nearest).save(fh, format="PNG"))
        print(f"wrote {png} (frame nearest t = {args.png_time:g} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
