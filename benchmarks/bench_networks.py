"""Detector speed by network shape: untrained SignNet exports of other widths, inputs and
activations beside the shipped model, and any trained files given, on the same frames.

    python benchmarks/bench_networks.py [--threads 2] [--frames 40] [--repeats 3] \\
        [--shape relu:8,16,32,48,64:320x256 ...] [--model FILE ...]

The time of ``detect`` (preprocessing, inference, decoding + NMS) does not depend on the
weights, so an untrained export of a shape times what a trained one of that shape would. Each
shape is exported here (needs torch and onnx, the `train` extra); the shipped model and every
``--model`` are timed as they are. All run call by call on the same rendered 640x480 frames
(interleaved, so a busy spell of the machine hits all alike), in the loop's thread with
``--threads`` intra-op threads as ``selfdrive sim`` runs them. Prints each one's median and
p95 milliseconds and its speed against the shipped model in the same run. A closed loop at
200 fps needs ``detect`` in about 2.5 ms (docs/models.md, "Lighter networks").
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

from selfdrive.bench import interleaved, rendered_frames, timing
from selfdrive.io.onnx import SHIPPED_MODEL_PATH, OnnxDetector
from selfdrive.types import CLASS_NAMES

#: The shapes of docs/models.md's table: activation, the five stage widths, input WxH.
DEFAULT_SHAPES = (
    "silu:16,32,48,64,96:320x256",
    "relu:16,32,48,64,96:320x256",
    "relu:12,24,32,48,64:320x256",
    "relu:8,16,32,48,64:320x256",
    "relu:8,16,24,32,48:320x256",
    "relu:16,32,48,64,96:256x192",
    "relu:12,24,32,48,64:256x192",
)


def parse_shape(text: str):
    """``activation:w1,..,w5:WxH`` as a SignNetSpec."""
    from selfdrive.train.model import SignNetSpec

    try:
        activation, widths, size = text.split(":")
        w_px, h_px = (int(v) for v in size.lower().split("x"))
        return SignNetSpec(w_px, h_px, len(CLASS_NAMES), tuple(int(v) for v in widths.split(",")), activation)
    except ValueError as err:
        raise SystemExit(f"bench_networks: shape '{text}' is not activation:w1,w2,w3,w4,w5:WxH ({err})") from None


def export_shape(text: str, folder: Path) -> Path:
    import torch

    from selfdrive.train.export import export_onnx
    from selfdrive.train.model import SignNet

    torch.manual_seed(0)
    net = SignNet(parse_shape(text)).eval()
    name = text.replace(":", "_").replace(",", "-")
    return export_onnx(net, folder / f"{name}.onnx")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=3, help="passes over the frames")
    parser.add_argument("--shape", action="append", default=None,
                        help="activation:w1,w2,w3,w4,w5:WxH (repeatable; default: the docs' table)")
    parser.add_argument("--no-shapes", action="store_true", help="time only the shipped model and --model files")
    parser.add_argument("--model", action="append", default=[], help="a trained .onnx to time too (repeatable)")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cpus, load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    frames = rendered_frames(args.frames)
    with tempfile.TemporaryDirectory() as tmp:
        entries = [("shipped signs.onnx", SHIPPED_MODEL_PATH)]
        shapes = [] if args.no_shapes else (args.shape or list(DEFAULT_SHAPES))
        entries += [(f"untrained {text}", export_shape(text, Path(tmp))) for text in shapes]
        entries += [(m, Path(m)) for m in args.model]
        dets = [(label, OnnxDetector(path, intra_op_num_threads=args.threads)) for label, path in entries]
        samples_ms = interleaved([det.detect for _, det in dets], frames * args.repeats, warm_up=5)
    rows = [timing(label, ms) for (label, _), ms in zip(dets, samples_ms, strict=True)]
    print(f"detect on {len(frames)} rendered 640x480 frames x {args.repeats}, {args.threads} intra-op threads")
    for row in rows:
        print(f"{row.name:44s} median {row.median_ms:6.2f} ms  p95 {row.p95_ms:6.2f} ms  "
              f"x{rows[0].median_ms / row.median_ms:4.2f} the shipped model's speed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
