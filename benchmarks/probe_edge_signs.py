"""How often sign models miss the signs the oracle sees, by how much of the sign is in view.

    python benchmarks/probe_edge_signs.py --seed 2027 --generate 50 --kind mission \\
        [--worlds 7,15,37] [--model PATH ...] [--class right] [--every 1]

Drives each generated world with the oracle (which boxes signs cut by the image edge, so it
drives every mission world) and, on every ``--every``-th frame where the oracle boxes a sign
of ``--class``, runs each model on that frame. A frame is a hit for a model when it gives a
box of that class with a score of at least ``--conf`` (0.8, the driving threshold) overlapping
the oracle's box (IoU >= 0.3; a cut sign's box is small and the model's may be a little off).

Prints, per model and per bucket of the visible fraction (the oracle's clipped box over the
sign face's whole box), the frames and the share missed; then per world the first frame the
oracle boxed the sign and the first frame each model did (a world where a model never does
is one where the robot cannot arm its turn). Prints numbers, asserts nothing.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from selfdrive.io.onnx import SHIPPED_MODEL_PATH, OnnxDetector
from selfdrive.sim.generate import generate_world, world_seed
from selfdrive.sim.oracle import OracleDetector
from selfdrive.sim.render import NEAR_M, faces_camera, upright_quads
from selfdrive.sim.runner import run_scenario
from selfdrive.sim.scenario import scenario_from_dict
from selfdrive.sim.world import Sign

BUCKETS = ((0.0, 0.15), (0.15, 0.3), (0.3, 0.6), (0.6, 1.01))


@dataclass
class Seen:
    """One frame where the oracle boxed the sign: the frame, the clipped and whole face box,
    and which image edge cuts it."""

    index: int
    visible: float
    box: tuple[float, float, float, float]
    full: tuple[float, float, float, float]
    edge: str
    scores: dict[str, float] = field(default_factory=dict)


def _iou(a, b) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    inter = max(0.0, w) * max(0.0, h)
    area = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / area if area > 0 else 0.0


def face_box(world, camera, pose, sign: Sign):
    base = world.upright_pose(sign)
    if not faces_camera(base, camera.position_world(pose)):
        return None
    for quad, kind in upright_quads(sign, base):
        if kind == "pole":
            continue
        uv, z = camera.project_points(pose, quad)
        if np.any(z < NEAR_M):
            return None
        return (float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max()))
    return None


def probe_world(
    scenario: dict, class_name: str, models: dict[str, OnnxDetector], every: int
) -> tuple[list[Seen], bool]:
    """The frames of one oracle-driven run where the oracle boxes a ``class_name`` sign, with
    each model's best score on it; and whether the oracle's run succeeded."""
    sc = scenario_from_dict(dict(scenario), "generated")
    seen: list[Seen] = []

    def hook(session):
        world, camera = session.world, session.camera
        oracle = OracleDetector(world, camera, max_range_m=sc.oracle.max_range_m)
        signs = [o for o in world.objects if isinstance(o, Sign) and o.class_name == class_name]
        w_px, h_px = camera.width_px, camera.height_px

        def sink(rec):
            if rec.frame.index % every:
                return
            pose = session.view_pose
            boxes = [d.box_px for d in oracle.detect(pose, session.view_t_s) if d.class_name == class_name]
            if not boxes:
                return
            for box in boxes:
                best = None
                for sign in signs:
                    full = face_box(world, camera, pose, sign)
                    if full is None:
                        continue
                    clipped = (max(full[0], 0), max(full[1], 0), min(full[2], w_px), min(full[3], h_px))
                    if _iou(clipped, box) > 0.9:
                        best = full
                if best is None:
                    continue
                area_full = (best[2] - best[0]) * (best[3] - best[1])
                area = (box[2] - box[0]) * (box[3] - box[1])
                edge = "".join(
                    name for name, cut in (("L", best[0] < 0), ("R", best[2] > w_px), ("T", best[1] < 0),
                                           ("B", best[3] > h_px)) if cut
                ) or "-"
                item = Seen(rec.frame.index, area / area_full, tuple(box), best, edge)
                for name, det in models.items():
                    score = 0.0
                    for d in det.detect(rec.frame.image):
                        if d.class_name == class_name and _iou(d.box_px, box) >= 0.3:
                            score = max(score, d.score)
                    item.scores[name] = score
                seen.append(item)

        return [sink]

    report, _ = run_scenario(sc, seed=sc.seed, detector="oracle", session_hook=hook)
    return seen, report.success


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=2027)
    parser.add_argument("--generate", type=int, default=50)
    parser.add_argument("--kind", default="mission")
    parser.add_argument("--worlds", default=None, help="comma-separated world indices (default: all)")
    parser.add_argument("--model", action="append", default=None, help="ONNX models (default: the shipped one)")
    parser.add_argument("--class", dest="class_name", default="right")
    parser.add_argument("--conf", type=float, default=0.8)
    parser.add_argument("--every", type=int, default=1)
    args = parser.parse_args()
    paths = args.model or [str(SHIPPED_MODEL_PATH)]
    models = {}
    for p in paths:
        name = Path(p).parent.name + "/" + Path(p).name if len(paths) > 1 else Path(p).name
        models[name] = OnnxDetector(p, conf=0.05, intra_op_num_threads=1)
    indices = [int(v) for v in args.worlds.split(",")] if args.worlds else list(range(args.generate))
    frames: list[Seen] = []
    per_world = []
    for i in indices:
        g = generate_world(world_seed(args.seed, i), args.kind, name=f"{args.kind}-{args.seed}-{i:03d}")
        seen, ok = probe_world(g.scenario, args.class_name, models, args.every)
        frames += seen
        first = {n: next((s.index for s in seen if s.scores[n] >= args.conf), None) for n in models}
        per_world.append((g.name, seen[0].index if seen else None, len(seen), first))
        print(f"{g.name}: oracle {'drove it' if ok else 'FAILED'}, first frame {per_world[-1][1]}, "
              f"{len(seen)} frames, most in view {max((s.visible for s in seen), default=0):.2f}; first hit "
              + ", ".join(f"{n} {v}" for n, v in first.items()), flush=True)
    print(f"\n{len(frames)} frames with a '{args.class_name}' box from the oracle, hit = score >= {args.conf}")
    for name in models:
        print(f"model {name}")
        for lo, hi in BUCKETS:
            for edge in ("-", "R", "other"):
                sel = [s for s in frames if lo <= s.visible < hi
                       and (s.edge == edge or (edge == "other" and s.edge not in ("-", "R")))]
                if not sel:
                    continue
                missed = sum(1 for s in sel if s.scores[name] < args.conf)
                sides = [min(s.box[2] - s.box[0], s.box[3] - s.box[1]) for s in sel]
                print(f"  visible {lo:.2f}-{min(hi, 1.0):.2f} cut {edge:5s}: {len(sel):5d} frames, "
                      f"missed {missed / len(sel):6.1%}, median shorter side {np.median(sides):5.1f} px")
        never = [w for w, first_o, _, first in per_world if first_o is not None and first[name] is None]
        print(f"  worlds never hit: {len(never)} of {len(per_world)} {never}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
