"""Detector speed: the float and the int8 sign model side by side on rendered 640x480 frames,
and decoding + NMS of a YOLOv5 output.

    python benchmarks/bench_detector.py [--model PATH] [--int8 PATH] [--frames 100] [--repeats 3]

For each model and 1 and 2 intra-op threads, call by call on the same frames (interleaved,
so a busy spell of the machine hits all of them alike), prints the median milliseconds of
preprocessing (letterbox, RGB, NCHW, /255), inference and decoding + NMS, their sum (median
and p95), for one thread the median CPU time of the calling thread (what a frame costs
whatever else runs on the machine), and each model's ratio to the float one. Without
``--int8`` the float model is quantized first (``selfdrive.train.quantize``, calibrated on
the rendered frames; the shipped recipe calibrates on 300 rendered training-like views).
Targets: float <= 10 ms; int8 <= 1.5 ms. Then decoding + NMS of a 25200 x 11 YOLOv5 candidate
array like a 640x640 model's output (target <= 1 ms).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from selfdrive.bench import int8_model_for, rendered_frames
from selfdrive.io.onnx import SHIPPED_MODEL_PATH, OnnxDetector
from selfdrive.perception.yolo import class_thresholds, letterbox_params, postprocess
from selfdrive.types import CLASS_NAMES


def yolov5_candidates(rng: np.random.Generator, n: int = 25200, objects: int = 5) -> np.ndarray:
    """A plausible raw YOLOv5 output: background rows of low objectness and, per object, a
    cluster of 12 overlapping confident rows."""
    out = np.zeros((1, n, 5 + len(CLASS_NAMES)), np.float32)
    out[0, :, 0:2] = rng.uniform(0, 640, (n, 2))
    out[0, :, 2:4] = rng.uniform(4, 120, (n, 2))
    out[0, :, 4] = rng.uniform(0, 0.3, n) ** 2
    out[0, :, 5:] = rng.uniform(0, 1, (n, len(CLASS_NAMES)))
    for k in range(objects):
        rows = rng.choice(n, 12, replace=False)
        centre = rng.uniform(100, 540, 2)
        out[0, rows, 0:2] = centre + rng.normal(0, 2, (12, 2))
        out[0, rows, 2:4] = 60 + rng.normal(0, 3, (12, 2))
        out[0, rows, 4] = rng.uniform(0.6, 0.95, 12)
        out[0, rows, 5:] = 0.05
        out[0, rows, 5 + k % len(CLASS_NAMES)] = 0.95
    return out


def median_ms(samples: list[float]) -> float:
    return statistics.median(samples) * 1e3


def time_stages(det: OnnxDetector, image: np.ndarray, into: dict[str, list[float]]) -> None:
    c0 = time.thread_time()
    t0 = time.perf_counter()
    tensor, lb = det.preprocess(image)
    t1 = time.perf_counter()
    raw = det.infer(tensor)
    t2 = time.perf_counter()
    postprocess(raw, det.layout, lb, det.class_names, det._thresholds, det.iou, mapping=det.convention.mapping)
    t3 = time.perf_counter()
    into["cpu"].append(time.thread_time() - c0)
    for key, value in (("pre", t1 - t0), ("infer", t2 - t1), ("post", t3 - t2), ("total", t3 - t0)):
        into[key].append(value)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=str(SHIPPED_MODEL_PATH))
    parser.add_argument("--int8", default=None, help="the int8 model (default: quantize --model here)")
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3, help="passes over the frames")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cpus, load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")

    frames = rendered_frames(args.frames)
    with tempfile.TemporaryDirectory() as tmp:
        int8 = int8_model_for(Path(args.model), args.int8, frames[:64], Path(tmp), print)
        runs = []
        for label, path in (("fp32", Path(args.model)), ("int8", int8)):
            for threads in (1, 2):
                det = OnnxDetector(path, conf=0.5, intra_op_num_threads=threads)
                for image in frames[:10]:
                    det.detect(image)
                runs.append((label, path, threads, det, {k: [] for k in ("pre", "infer", "post", "total", "cpu")}))
        for _ in range(args.repeats):
            for image in frames:
                for *_, det, into in runs:
                    time_stages(det, image, into)
    base = {threads: median_ms(into["total"]) for label, _, threads, _, into in runs if label == "fp32"}
    w_px, h_px = runs[0][3].input_size_px
    print(f"{len(frames)} rendered 640x480 frames x {args.repeats}, input {w_px}x{h_px}, pad {runs[0][3].pad_value}")
    for label, path, threads, _, t in runs:
        cpu = f"cpu {median_ms(t['cpu']):5.2f} ms" if threads == 1 else "cpu     -   "
        total = median_ms(t["total"])
        print(f"{label} {path.name:14s} {threads} thread{'s' if threads > 1 else ' '}: pre {median_ms(t['pre']):5.2f} "
              f"infer {median_ms(t['infer']):5.2f} post {median_ms(t['post']):5.2f} | total median {total:5.2f} "
              f"p95 {np.percentile(t['total'], 95) * 1e3:5.2f} ms | {cpu} | x{base[threads] / total:.2f} "
              f"the fp32 speed (target: fp32 <= 10 ms, int8 <= 1.5 ms)")

    rng = np.random.default_rng(0)
    candidates = yolov5_candidates(rng)
    lb = letterbox_params(640, 480, 640, 640)
    thresholds = class_thresholds(0.5, CLASS_NAMES)
    times = []
    for _ in range(200):
        t0 = time.perf_counter()
        postprocess(candidates, "v5", lb, CLASS_NAMES, thresholds, 0.4)
        times.append(time.perf_counter() - t0)
    print(f"YOLOv5 25200x11 decode + NMS median {median_ms(times):.3f} ms (target <= 1 ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
