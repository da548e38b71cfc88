"""Lane perception speed: the strip-only chain against the same chain on the full frame.

Run: python benchmarks/bench_lane.py [--reps 1000]

Times ``observe_lane`` (converts and thresholds only the three ROI strips) and
``observe_lane_full_frame`` (the original's order: the whole frame, then crop) on the same
realistic 640x480 frame in the same run, interleaved so both see the same machine load, and
prints the medians in ms and their ratio. Target (issue 2): strips <= 0.3 ms, ratio about 5x.
If the simulator's renderer is available, a rendered frame is measured as well.
"""

from __future__ import annotations

import argparse
import statistics
import time

import cv2
import numpy as np

from selfdrive.config import LaneConfig
from selfdrive.perception.lane import observe_lane, observe_lane_full_frame

YELLOW_BGR = (0, 180, 255)


def synthetic_frame(width_px: int = 640, height_px: int = 480, seed: int = 0) -> np.ndarray:
    """A dark, textured mat seen in perspective: yellow line on the left, white edge on the right."""
    rng = np.random.default_rng(seed)
    # mat: dark grey with a vertical brightness gradient, coarse blotches and fine grain
    rows = np.linspace(35, 70, height_px, dtype=np.float32)[:, None]
    blotch = cv2.resize(rng.normal(0, 8, (12, 16)).astype(np.float32), (width_px, height_px))
    grain = rng.normal(0, 4, (height_px, width_px)).astype(np.float32)
    grey = np.clip(rows + blotch + grain, 0, 255)
    img = np.dstack([grey * 0.95, grey, grey * 1.05]).clip(0, 255).astype(np.uint8)
    horizon = int(0.34 * height_px)

    def band(x_bottom: float, x_top: float, w_bottom: float, w_top: float, color) -> None:
        pts = np.array(
            [
                [x_bottom - w_bottom / 2, height_px],
                [x_bottom + w_bottom / 2, height_px],
                [x_top + w_top / 2, horizon],
                [x_top - w_top / 2, horizon],
            ]
        )
        cv2.fillPoly(img, [np.round(pts * 16).astype(np.int32)], color, cv2.LINE_AA, shift=4)

    band(0.11 * width_px, 0.42 * width_px, 0.035 * width_px, 0.004 * width_px, YELLOW_BGR)
    band(0.97 * width_px, 0.58 * width_px, 0.03 * width_px, 0.004 * width_px, (215, 220, 225))
    # a few faded yellow specks, as on a worn mat
    for _ in range(6):
        x, y = int(rng.integers(0, width_px // 2)), int(rng.integers(horizon, height_px))
        cv2.circle(img, (x, y), int(rng.integers(1, 3)), YELLOW_BGR, -1)
    img = cv2.GaussianBlur(img, (3, 3), 0.8)  # camera softness
    noise = rng.normal(0, 3, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def rendered_frame() -> np.ndarray | None:
    """A frame from the simulator's renderer at the start of the default mission, if present."""
    try:
        from selfdrive.sim.camera import CameraSpec
        from selfdrive.sim.render import Renderer
        from selfdrive.sim.world import World, default_full_mission_spec

        world = World.from_spec(default_full_mission_spec())
        renderer = Renderer(world, CameraSpec())
        out = renderer.render(world.route.pose_at(0.5), 0.0, None, np.random.default_rng(0))
    except Exception as err:  # the simulator is optional here: report and go on
        print(f"(simulator frame skipped: {type(err).__name__}: {err})")
        return None
    image = getattr(out, "image", out)
    if not (isinstance(image, np.ndarray) and image.ndim == 3 and image.dtype == np.uint8):
        print("(simulator frame skipped: render() did not return a BGR image)")
        return None
    return image


def time_pair(image: np.ndarray, cfg: LaneConfig, reps: int) -> tuple[float, float]:
    """Median ms of the strip chain and of the full-frame chain, timed alternately."""
    for _ in range(20):  # warm up caches and OpenCV's dispatch
        observe_lane(image, cfg)
        observe_lane_full_frame(image, cfg)
    strips, full = [], []
    clock = time.perf_counter_ns
    for _ in range(reps):
        t0 = clock()
        observe_lane(image, cfg)
        t1 = clock()
        observe_lane_full_frame(image, cfg)
        t2 = clock()
        strips.append(t1 - t0)
        full.append(t2 - t1)
    return statistics.median(strips) / 1e6, statistics.median(full) / 1e6


def report(name: str, image: np.ndarray, cfg: LaneConfig, reps: int) -> None:
    obs = observe_lane(image, cfg)
    same = obs == observe_lane_full_frame(image, cfg)
    strips_ms, full_ms = time_pair(image, cfg, reps)
    h, w = image.shape[:2]
    print(
        f"{name} {w}x{h}: line found={obs.found} x={obs.x_px:.1f} px, identical results={same}\n"
        f"  observe_lane (strips)     median {strips_ms:.3f} ms\n"
        f"  observe_lane_full_frame   median {full_ms:.3f} ms\n"
        f"  ratio full/strips         {full_ms / strips_ms:.1f}x"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=1000, help="timed repetitions per chain")
    args = parser.parse_args()
    cfg = LaneConfig()
    print(f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads, {args.reps} repetitions")
    report("synthetic", synthetic_frame(), cfg, args.reps)
    sim = rendered_frame()
    if sim is not None:
        report("simulator", sim, cfg, args.reps)


if __name__ == "__main__":
    main()
