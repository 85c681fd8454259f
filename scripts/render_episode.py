"""Render one episode of ridegym's side view to an animated GIF.

Runs a named scenario (or ``training`` for a sampled one) with ``render_mode="rgb_array"`` under
a passive controller (the base damping held: thesis 2.5 / 3.0 N s/mm) or random actions, keeps
frames at the env's ``metadata["render_fps"]`` (one frame per 1/fps of simulated time), and
writes the GIF atomically (a temporary file in the same folder, then ``os.replace``).

Usage: ``python scripts/render_episode.py --scenario road_step --controller passive --out road_step.gif``
(``--png frame.png`` also saves the frame at ``--png-time`` seconds for a quick look).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, fields
from pathlib import Path

import gymnasium
import numpy as np
from PIL import Image

import ridegym
from ridegym.files import atomic_write


@dataclass
class Args:
    scenario: str = "road_step"
    """a named scenario (ridegym.SCENARIO_NAMES) or 'training' (a sampled one)"""
    controller: str = "passive"
    """'passive' (the base damping held) or 'random' (uniform random actions)"""
    seed: int = 0
    """seed of the reset (training sampler) and of the random actions"""
    control_hz: float = 100.0
    """control rate [Hz]"""
    fps: float = 0.0
    """frames per second of the GIF (0: the env's metadata render_fps)"""
    seconds: float = 0.0
    """simulated seconds to render (0: the whole episode)"""
    out: str = "episode.gif"
    """GIF to write"""
    png: str = ""
    """also write the frame at --png-time as a PNG (empty: no PNG)"""
    png_time: float = 1.0
    """time of the PNG frame [s]"""


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    for f in fields(Args):
        kind = f.type if not isinstance(f.type, str) else {"int": int, "float": float, "str": str}[f.type]
        parser.add_argument("--" + f.name.replace("_", "-"), type=kind, default=f.default)
    args = Args(**vars(parser.parse_args()))
    if args.controller not in ("passive", "random"):
        parser.error(f"--controller must be 'passive' or 'random', got {args.controller!r}")
    if args.scenario != "training" and args.scenario not in ridegym.SCENARIO_NAMES:
        parser.error(f"--scenario must be 'training' or one of {', '.join(ridegym.SCENARIO_NAMES)}")
    return args


if __name__ == "__main__":
    args = parse_args()
    env = gymnasium.make(ridegym.ENV_ID, scenario=args.scenario, control_hz=args.control_hz, render_mode="rgb_array")
    fps = args.fps or env.metadata["render_fps"]
    obs, info = env.reset(seed=args.seed)
    duration = env.unwrapped.scenario.duration_s
    seconds = min(args.seconds, duration) if args.seconds > 0 else duration
    if args.controller == "passive":
        base = np.asarray(env.unwrapped.settings.initial_damping_n_s_per_m)
        action_at = lambda k: ridegym.damping_to_action(base)  # noqa: E731
    else:
        env.action_space.seed(args.seed)
        action_at = lambda k: env.action_space.sample()  # noqa: E731

    dt = 1.0 / args.control_hz
    frames = [env.render()]  # t = 0
    frame_times = [0.0]
    png_frame, png_best = frames[0], abs(args.png_time)
    k, done = 0, False
    while not done and k * dt < seconds - 1e-9:
        obs, reward, terminated, truncated, info = env.step(action_at(k))
        k += 1
        done = terminated or truncated
        t = k * dt
        # one frame per 1/fps of simulated time (and always the last one)
        if t + 1e-9 >= len(frames) / fps or done:
            frames.append(env.render())
            frame_times.append(t)
            if abs(t - args.png_time) < png_best:
                png_frame, png_best = frames[-1], abs(t - args.png_time)
    env.close()

    out = Path(args.out)
    images = [Image.fromarray(f) for f in frames]
    atomic_write(out, lambda fh: images[0].save(
        fh, format="GIF", save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0))
    print(f"wrote {out}: {len(frames)} frames of {frames[0].shape[1]}x{frames[0].shape[0]} at {fps:g} fps, "
          f"{frame_times[-1]:.2f} s of {info.get('episode_metrics', {}).get('scenario', args.scenario)!r} "
          f"({args.controller} controller, {args.control_hz:g} Hz control)")
    if "episode_metrics" in info:
        m = info["episode_metrics"]
        print(f"  grip index front {m['front_grip_index']:.3f}, rear {m['rear_grip_index']:.3f}, "
              f"average {m['average_grip_index']:.3f}; failure: {info['failure'] or 'none'}")
    if args.png:
        png = Path(args.png)
        atomic_write(png, lambda fh: Image.fromarray(png_frame).save(fh, format="PNG"))
        print(f"wrote {png} (frame nearest t = {args.png_time:g} s)")
