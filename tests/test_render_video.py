"""Videos at any control rate: one frame every round(control_hz / fps) steps, a GIF that plays in
real time at about 25 frames/s (not one frame per control step: 1000 fps at 1 kHz)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from PIL import Image

import ridegym
from ridegym.envs.render import VIDEO_FPS, frame_skip, record_episode, write_gif

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("control_hz, steps, fps", [(100, 4, 25.0), (1000, 40, 25.0), (10_000, 400, 25.0),
                                                    (30, 1, 30.0), (60, 2, 30.0)])
def test_frame_skip_keeps_real_time_at_a_playable_rate(control_hz, steps, fps):
    assert frame_skip(control_hz) == (steps, fps)


@pytest.mark.parametrize("bad", [0.0, -5.0, float("nan")])
def test_frame_skip_refuses_a_bad_rate(bad):
    with pytest.raises(ValueError, match="control_hz"):
        frame_skip(bad)
    with pytest.raises(ValueError, match="fps"):
        frame_skip(100, bad)


def _gif(path: Path) -> tuple[int, list[int], tuple[int, int]]:
    with Image.open(path) as im:
        durations = []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info["duration"])
        return im.n_frames, durations, im.size


@pytest.mark.parametrize("control_hz", [100, 1000])
def test_video_frame_count_and_rate(tmp_path, control_hz):
    """0.4 s of riding: 10 frames after the first at 25 frames/s (40 ms each), at either rate."""
    env = gymnasium.make(ridegym.ENV_ID, scenario=ridegym.make_scenario("step", duration_s=0.4), control_hz=control_hz)
    env.reset(seed=0)
    action = ridegym.damping_to_action(np.asarray(env.unwrapped.settings.initial_damping_n_s_per_m))
    frames, times, fps, _ = record_episode(env, lambda k: action, fps=VIDEO_FPS, width=64, height=36)
    env.close()
    assert fps == 25.0
    assert len(frames) == 11 and times == pytest.approx([0.04 * k for k in range(11)])
    assert frames[0].shape == (36, 64, 3) and not np.array_equal(frames[0], frames[-1])
    n, durations, size = _gif(write_gif(tmp_path / "v.gif", frames, fps))
    assert n == 11 and size == (64, 36)
    assert set(durations) == {40}  # 1000 / 40 ms = 25 frames per second: 0.4 s plays in 0.44 s with the first


@pytest.mark.slow  # a fresh interpreter: imports and the kernels loaded again
def test_render_script_writes_a_playable_gif_at_1_khz(tmp_path):
    out = tmp_path / "e.gif"
    run = subprocess.run([sys.executable, str(ROOT / "scripts" / "render_episode.py"), "--control-hz", "1000",
                          "--seconds", "0.2", "--width", "48", "--height", "32", "--out", str(out)],
                         capture_output=True, text=True, cwd=ROOT, timeout=300,
                         env=os.environ | {"PYTHONPATH": str(ROOT)})
    assert run.returncode == 0, run.stderr
    n, durations, size = _gif(out)
    assert n == 6 and set(durations) == {40} and size == (48, 32)
    assert "at 25 fps (one per 40 control steps)" in run.stdout
