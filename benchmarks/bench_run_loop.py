"""Run-loop overhead and frame-to-command latency.

    python benchmarks/bench_run_loop.py [--frames N] [--detector-ms D]

1. Overhead: the loop's own work per frame (Pipeline.step without the detector) minus lane
   perception alone, on rendered 640x480 frames, as medians from the same run.
2. Latency: run_live on a paced 30 fps stream with a detector that takes D ms in its own
   thread: frame-to-command latency p50/p95, against the detector's own latency.
Targets: overhead <= 2 ms; latency p95 <= detector latency + 3 ms (lane control does not
wait for the detector).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from selfdrive.app import Pipeline, run_live
from selfdrive.config import Config
from selfdrive.control.driver import Driver
from selfdrive.io.base import ChassisBase, SourceBase
from selfdrive.perception.lane import observe_lane
from selfdrive.sim.render import Renderer
from selfdrive.sim.world import World, default_full_mission_spec
from selfdrive.types import Detection, Frame


def rendered_frames(n: int) -> list[np.ndarray]:
    world = World.from_spec(default_full_mission_spec())
    r = Renderer(world)
    return [r.render(world.route.pose_at(0.01 * i), i / 30.0) for i in range(n)]


class Frames(SourceBase):
    def __init__(self, images: list[np.ndarray]) -> None:
        self.images, self.i = images, 0

    def read(self):
        if self.i >= len(self.images):
            return None
        f = Frame(self.images[self.i], self.i / 30.0, self.i)
        self.i += 1
        return f

    def close(self) -> None:
        pass


class Null(ChassisBase):
    def send(self, cmd) -> None:
        pass

    def close(self) -> None:
        pass


class SlowDetector:
    def __init__(self, ms: float) -> None:
        self.s = ms / 1000.0

    def detect(self, image):
        t_end = time.perf_counter() + self.s
        while time.perf_counter() < t_end:  # busy, like inference
            pass
        return (Detection("go", (10.0, 10.0, 40.0, 40.0), 0.9),)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--detector-ms", type=float, default=8.0)
    a = ap.parse_args()
    images = rendered_frames(a.frames)
    cfg = Config()

    perc, step = [], []
    pipe = Pipeline(Driver(cfg))
    for i, img in enumerate(images):
        t0 = time.perf_counter()
        observe_lane(img, cfg.lane)
        t1 = time.perf_counter()
        pipe.step(Frame(img, i / 30.0, i), (), t1, time.perf_counter)
        t2 = time.perf_counter()
        perc.append(t1 - t0)
        step.append(t2 - t1)
    p_ms = statistics.median(perc) * 1e3
    s_ms = statistics.median(step) * 1e3
    print(f"lane perception alone        median {p_ms:.3f} ms")
    print(f"Pipeline.step (perception + core) median {s_ms:.3f} ms")
    print(f"loop overhead beyond perception  {s_ms - p_ms:.3f} ms (target <= 2 ms)")

    det = SlowDetector(a.detector_ms)
    summary = run_live(Frames(images), Null(), Driver(cfg), detector=det, pace=True)
    print(f"run_live with a {a.detector_ms:.1f} ms detector: {summary.frames} frames at {summary.fps:.1f} fps")
    print(f"  frame-to-command latency p50 {summary.latency_ms_p50:.2f} ms, p95 {summary.latency_ms_p95:.2f} ms "
          f"(target p95 <= {a.detector_ms + 3:.1f} ms)")


if __name__ == "__main__":
    main()
