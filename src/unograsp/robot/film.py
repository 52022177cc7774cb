"""``robot run --animate``: a short film of each executed removal, from a fixed oblique camera.

The executors call a ``frames`` hook between their physics chunks (None by
default: nothing is rendered). :class:`Film` is that hook: it reads the state
as it is (it never steps, and it leaves model and data as they were) and
renders an RGB frame whenever at least :data:`FRAME_SECONDS` of simulated time
have passed, so each frame's duration in the GIF is the simulated time it
stands for.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FRAME_SECONDS = 0.06  # simulated time between frames, at least (3 lift chunks; GIFs count in 10 ms units)
SIZE = (320, 240)  # width, height; smaller when the world's images are smaller (one GL buffer serves both)
LAST_HOLD_MS = 1000.0  # the last frame stays up a second before the GIF loops


class Film:
    """Frames of one execution in ``world``, rendered with ``renderer`` (the world's observation renderer).

    Call the instance between physics chunks; :meth:`save` writes the GIF.
    """

    def __init__(self, world, renderer, arm: bool = False):
        mj = world.mujoco
        self.world, self.renderer, self.mj = world, renderer, mj
        self.times: list[float] = []
        self.images: list[np.ndarray] = []
        self.cam = mj.MjvCamera()
        self.cam.type = mj.mjtCamera.mjCAMERA_FREE
        b = world.bin_spec
        span = max(b.half_x, b.half_y)
        # Oblique over the bin; with the arm wider and shifted toward its base (at -y): the whole arm in frame.
        self.cam.lookat[:] = (0.0, -0.12 if arm else 0.0, 0.15 if arm else 0.05)
        self.cam.distance = max(1.1, 4.5 * span) if arm else max(0.5, 3.4 * span)
        self.cam.azimuth, self.cam.elevation = 45.0 if arm else 60.0, -50.0  # steep enough to see over the walls
        self.opt = mj.MjvOption()  # the default groups (0-2): bin, objects, jaw and arm geoms; sites hidden
        self.width = min(SIZE[0], world.width)
        self.height = min(SIZE[1], world.height)

    def __call__(self) -> None:
        t = float(self.world.data.time)
        if self.times and 0.0 <= t - self.times[-1] < FRAME_SECONDS - 0.5 * self.world.model.opt.timestep:
            return
        self.times.append(t)
        self.images.append(self._render())

    def _render(self) -> np.ndarray:
        r, w = self.renderer, self.world
        if getattr(r, "_model", None) is not w.model:
            r.set_model(w.model)
        return r.render_rgb(w.data, self.cam, self.width, self.height, self.opt)

    def durations_ms(self) -> list[float]:
        """Each frame's simulated duration in milliseconds (the last one held :data:`LAST_HOLD_MS`)."""
        gaps = [(b - a) * 1000.0 for a, b in zip(self.times, self.times[1:])]
        # A restored state can set the clock back: such a frame gets the nominal interval.
        return [g if g > 0 else FRAME_SECONDS * 1000.0 for g in gaps] + [LAST_HOLD_MS] * bool(self.times)

    def save(self, out: Path) -> bool:
        """Write the animated GIF; False when it has no frames.

        Durations go in milliseconds, as imageio 2.38's pillow plugin reads them.
        """
        import imageio.v3 as iio

        from unograsp.runs import write_bytes_atomic

        if not self.images:
            return False
        out.parent.mkdir(parents=True, exist_ok=True)
        data = iio.imwrite("<bytes>", np.stack(self.images), extension=".gif", duration=self.durations_ms(), loop=0)
        write_bytes_atomic(out, data)  # never a cut-short GIF
        return True


def film_name(key: tuple) -> str:
    """``<episode>_step<N>_<object>.gif`` from an execution key (scenario, kind, [history], step, object).

    Closed episodes name the removals that made the state (``closed-after-3-5``): one file per execution.
    """
    kind, step, oid = str(key[1]), int(key[-2]), int(key[-1])
    history = key[2] if len(key) > 4 else ()
    episode = kind + (f"-after-{'-'.join(str(int(o)) for _, o in history)}" if history else "")
    return f"{episode}_step{step:02d}_{oid}.gif"
