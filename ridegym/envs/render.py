"""rgb_array frames: a side view of the bike on the road, suspension travel and tyre forces.

Drawn with Pillow (a matplotlib dependency): the road from 2.9 m behind to 1.1 m ahead of the front contact,
wheels on their unsprung positions, the sprung body between its axle points, springs coloured
by travel (green free, red at the stops), a travel gauge beside each wheel (rebound limit at the
top, static ride height at the tick, compression limit at the bottom), tyre-force bars (grey
tick: static load; full bar: twice it) and a readout.
Vertical motion is exaggerated by ``vertical_gain`` so millimetres show.

:func:`record_episode` keeps one frame every :func:`frame_skip` control steps, so a video plays in
real time at a rate players show (about :data:`VIDEO_FPS`) at any control rate: at 1 kHz control
it draws one frame in 40 steps, not one per step (the env's ``metadata["render_fps"]`` is the
control rate: one frame per step, as Gymnasium's recorders take them). :func:`write_gif` writes the
frames whole (a temporary file, then ``os.replace``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ridegym.physics import dynamics as dyn
from ridegym.physics.params import VehicleParams
from ridegym.physics.roads import ROAD_DX_M

__all__ = ["SideViewRenderer", "VIDEO_FPS", "frame_skip", "record_episode", "write_gif"]

#: the frame rate a video aims at [frames/s]: a whole number of GIF centiseconds (4) per frame
VIDEO_FPS = 25.0


def frame_skip(control_hz: float, fps: float = VIDEO_FPS) -> tuple[int, float]:
    """``(steps, frame_rate)``: keep one frame every ``steps`` control steps (at least 1), which
    plays in real time at ``frame_rate = control_hz / steps`` frames per second, the rate nearest
    ``fps`` a whole number of steps allows (``fps`` itself where ``control_hz`` is a multiple)."""
    if not (np.isfinite(control_hz) and control_hz > 0):
        raise ValueError(f"control_hz must be a positive number, got {control_hz!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    steps = max(1, int(round(control_hz / fps)))
    return steps, control_hz / steps


def record_episode(env, act: Callable[[int], np.ndarray], seconds: float | None = None, fps: float = VIDEO_FPS,
                   width: int = 640, height: int = 360) -> tuple[list[np.ndarray], list[float], float, dict]:
    """Run ``env`` (reset already) with ``act(step)`` as the action of each control step for
    ``seconds`` of simulated time (None: to the episode's end) and draw a ``width`` x ``height``
    frame at t = 0, after every :func:`frame_skip` steps and at the end.

    :returns: ``(frames, frame_times_s, frame_rate, last_info)``; the frames play in real time at
        ``frame_rate`` (the last one may follow a shorter interval).
    """
    base = env.unwrapped
    control_hz = float(base.settings.control_hz)
    steps, rate = frame_skip(control_hz, fps)
    renderer = SideViewRenderer(base.settings.params, width=width, height=height)
    limit = base.scenario.duration_s if seconds is None else seconds
    frames, times = [renderer.frame(base)], [0.0]
    k, done, info = 0, False, {}
    while not done and k / control_hz < limit - 1e-9:
        _, _, terminated, truncated, info = env.step(act(k))
        k += 1
        done = terminated or truncated
        if k % steps == 0 or done or k / control_hz >= limit - 1e-9:
            frames.append(renderer.frame(base))
            times.append(k / control_hz)
    return frames, times, rate, info


def write_gif(path: str | Path, frames: list[np.ndarray], fps: float) -> Path:
    """Write ``frames`` as a looping GIF playing at ``fps`` (GIF keeps whole centiseconds per frame)."""
    from PIL import Image

    from ridegym.core.files import atomic_write

    images = [Image.fromarray(f) for f in frames]
    duration_ms = 10 * max(1, int(round(100.0 / fps)))
    atomic_write(Path(path), lambda fh: images[0].save(fh, format="GIF", save_all=True, append_images=images[1:],
                                                         duration=duration_ms, loop=0))
    return Path(path)


class SideViewRenderer:
    """Renders frames of a :class:`~ridegym.envs.env.Motorcycle5DOFEnv`."""

    def __init__(self, params: VehicleParams, width: int = 640, height: int = 360, vertical_gain: float = 3.0):
        self.params = params
        self.width, self.height = width, height
        self.vertical_gain = vertical_gain
        self.px_per_m = width / 4.0

    def frame(self, env) -> np.ndarray:
        from PIL import Image, ImageDraw

        p = self.params
        engine = env.engine
        s = engine.state[0]
        img = Image.new("RGB", (self.width, self.height), (245, 245, 240))
        draw = ImageDraw.Draw(img)
        k = self.px_per_m
        gain = self.vertical_gain
        ground_y = self.height * 0.78
        x_front = s[dyn.S_X]
        x0_px = self.width * 0.72  # front contact drawn here

        def to_px(x_m: float, z_m: float) -> tuple[float, float]:
            return x0_px + (x_m - x_front) * k, ground_y - z_m * k * gain

        # road
        xs = x_front + (np.arange(self.width) - x0_px) / k
        road = np.interp(xs, engine.road_start[0] + ROAD_DX_M * np.arange(engine.road.shape[1]), engine.road[0])
        pts = [(float(i), float(ground_y - h * k * gain)) for i, h in enumerate(road)]
        draw.line(pts, fill=(90, 80, 70), width=3)

        a, b = p.cog_to_front_axle_m, p.cog_to_rear_axle_m
        radius = p.front_tyre_rolling_radius_m
        z_body = s[dyn.S_Z]
        theta = s[dyn.S_PITCH]
        z_front_body = z_body + a * theta
        z_rear_body = z_body - b * theta
        lift = 0.30  # drawn height of the body above the axles [m]
        wheels = ((x_front, s[dyn.S_ZFU], s[dyn.S_FTF], p.front_static_tyre_load_n, z_front_body,
                   p.front_compression_limit_m, p.front_rebound_limit_m),
                  (x_front - p.wheelbase_m, s[dyn.S_ZRU], s[dyn.S_FTR], p.rear_static_tyre_load_n, z_rear_body,
                   p.rear_compression_limit_m, p.rear_rebound_limit_m))
        body_pts = []
        for x_w, z_w, force, static, z_b, lim_c, lim_r in wheels:
            cx, cy = to_px(x_w, z_w)
            cy -= radius * k
            r_px = radius * k
            draw.ellipse((cx - r_px, cy - r_px, cx + r_px, cy + r_px), outline=(30, 30, 30), width=4)
            bx, by = to_px(x_w, z_b)
            by -= (radius + lift) * k
            travel = z_w - z_b
            frac = np.clip(travel / lim_c if travel > 0 else -travel / lim_r, 0.0, 1.0)
            colour = (int(60 + 195 * frac), int(170 - 120 * frac), 60)
            draw.line((cx, cy, bx, by), fill=colour, width=6)
            body_pts.append((bx, by))
            # tyre-force bar under the wheel, grey tick at the static load
            bar = 80.0 * min(force / (2.0 * static), 1.0)  # full bar: twice the static load
            draw.rectangle((cx - 8, self.height - 10 - bar, cx + 8, self.height - 10), fill=(40, 90, 200))
            tick = self.height - 10 - 40.0
            draw.line((cx - 12, tick, cx + 12, tick), fill=(120, 120, 120), width=2)
            draw.text((cx + 14, self.height - 24), f"{force:6.0f} N", fill=(20, 20, 20))
            # travel gauge beside the wheel: rebound limit (top) .. static (tick) .. compression limit
            gx, g_top, g_len = cx - r_px - 18, cy - r_px, 2 * r_px
            g_static = g_top + g_len * lim_r / (lim_r + lim_c)
            marker = g_top + g_len * float(np.clip((travel + lim_r) / (lim_r + lim_c), 0.0, 1.0))
            draw.rectangle((gx - 3, g_top, gx + 3, g_top + g_len), outline=(90, 90, 90))
            draw.line((gx - 6, g_static, gx + 6, g_static), fill=(120, 120, 120), width=1)
            draw.rectangle((gx - 3, min(g_static, marker), gx + 3, max(g_static, marker)), fill=colour)
            draw.text((gx - 14, g_top + g_len + 2), f"{1000 * travel:5.1f} mm", fill=(20, 20, 20))
        # the body: a slab over the two suspension tops, tilting with them (pitch x vertical gain)
        (fx, fy), (rx, ry) = body_pts
        ux, uy = fx - rx, fy - ry
        norm = max((ux * ux + uy * uy) ** 0.5, 1e-9)
        nx, ny = uy / norm, -ux / norm  # normal pointing up on screen
        thick = 0.18 * k
        draw.polygon([(rx, ry), (fx, fy), (fx + nx * thick * 0.7, fy + ny * thick * 0.7),
                      (rx + nx * thick, ry + ny * thick)], fill=(200, 60, 40), outline=(120, 30, 20))
        cog = (rx + ux * b / p.wheelbase_m + nx * thick * 0.5, ry + uy * b / p.wheelbase_m + ny * thick * 0.5)
        draw.ellipse((cog[0] - 4, cog[1] - 4, cog[0] + 4, cog[1] + 4), fill=(20, 20, 20))
        obs = engine.observe()[0]
        draw.text(
            (10, 10),
            f"t {s[dyn.S_T]:5.2f} s   v {s[dyn.S_SPEED]:4.1f} m/s   brake {obs[0]:4.1f} bar   bank {obs[1]:5.1f} deg\n"
            f"travel F {1000 * obs[3]:6.1f} mm  R {1000 * obs[4]:6.1f} mm   (vertical x{self.vertical_gain:g})",
            fill=(20, 20, 20),
        )
        return np.asarray(img, dtype=np.uint8)

