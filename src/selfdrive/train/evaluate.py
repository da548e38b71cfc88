"""Score a detector on a labelled image set: mAP@0.5, per-class precision/recall, confusion matrix.

    python -m selfdrive.train.evaluate --model src/selfdrive/models/signs.onnx \\
        --data /work/data/signs_heldout --json heldout_metrics.json

The set is a folder written by :mod:`selfdrive.train.dataset` (``images/*.jpg`` with YOLO
labels in ``labels/*.txt``). The model runs through :class:`selfdrive.io.onnx.OnnxDetector`,
so the score covers the whole shipped pipeline: letterbox, inference, decoding and NMS.
Needs no torch.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from selfdrive.perception.yolo import box_iou
from selfdrive.types import CLASS_NAMES, Detection

#: IoU at which a detection counts as finding a labelled object.
MATCH_IOU = 0.5


@dataclass(frozen=True, slots=True)
class LabelledImage:
    """One image of a set: its path, size and labelled boxes (source pixels, class indices)."""

    image_path: Path
    width_px: int
    height_px: int
    boxes_xyxy: np.ndarray = field(repr=False)
    classes: np.ndarray = field(repr=False)


@dataclass(frozen=True, slots=True)
class ClassScore:
    """How a detector did on one class."""

    ap50: float
    precision: float
    recall: float
    labels: int
    detections: int


@dataclass(frozen=True, slots=True)
class EvalReport:
    """mAP@0.5 over the classes that have labels, each class's scores at the operating
    threshold ``conf`` and the confusion matrix ``[nc + 1, nc + 1]`` (rows: true class, last row
    = no object; columns: detected class, last column = missed)."""

    map50: float
    per_class: dict[str, ClassScore]
    confusion: np.ndarray = field(repr=False)
    class_names: tuple[str, ...]
    conf: float
    images: int

    def as_dict(self) -> dict[str, object]:
        return {
            "map50": round(self.map50, 4),
            "conf": self.conf,
            "images": self.images,
            "per_class": {
                name: {
                    "ap50": round(s.ap50, 4),
                    "precision": round(s.precision, 4),
                    "recall": round(s.recall, 4),
                    "labels": s.labels,
                    "detections": s.detections,
                }
                for name, s in self.per_class.items()
            },
            "confusion": {
                "rows_true": [*self.class_names, "background"],
                "cols_detected": [*self.class_names, "missed"],
                "counts": self.confusion.astype(int).tolist(),
            },
        }

    def table(self) -> str:
        """The report as a plain-text table."""
        lines = [f"mAP@0.5 = {self.map50:.4f} on {self.images} images (conf {self.conf})"]
        lines.append(f"{'class':<10} {'AP50':>6} {'P':>6} {'R':>6} {'labels':>7} {'dets':>6}")
        for name, s in self.per_class.items():
            lines.append(
                f"{name:<10} {s.ap50:6.3f} {s.precision:6.3f} {s.recall:6.3f} "
                f"{s.labels:7d} {s.detections:6d}"
            )
        heads = [n[:6] for n in self.class_names] + ["missed"]
        lines.append("confusion (rows true, columns detected):")
        lines.append(" " * 11 + " ".join(f"{h:>6}" for h in heads))
        for name, row in zip([*self.class_names, "backgr"], self.confusion, strict=True):
            lines.append(f"{name:<10} " + " ".join(f"{int(v):6d}" for v in row))
        return "\n".join(lines)


def read_labels(label_path: Path, width_px: int, height_px: int) -> tuple[np.ndarray, np.ndarray]:
    """YOLO labels (``class cx cy w h``, normalised) as source-pixel xyxy boxes and classes."""
    rows = []
    if label_path.is_file():
        for line in label_path.read_text().splitlines():
            parts = line.split()
            if len(parts) == 5:
                rows.append([float(p) for p in parts])
    if not rows:
        return np.zeros((0, 4)), np.zeros(0, dtype=np.int64)
    arr = np.asarray(rows)
    cx, cy = arr[:, 1] * width_px, arr[:, 2] * height_px
    w, h = arr[:, 3] * width_px, arr[:, 4] * height_px
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    return boxes, arr[:, 0].astype(np.int64)


def load_set(folder: str | Path) -> list[LabelledImage]:
    """Every labelled image of a dataset folder, in name order."""
    import cv2

    root = Path(folder)
    images = sorted((root / "images").glob("*.jpg")) + sorted((root / "images").glob("*.png"))
    if not images:
        raise FileNotFoundError(f"No images in '{root / 'images'}'; generate the set first.")
    out = []
    for path in sorted(images):
        size = _image_size(path)
        if size is None:
            img = cv2.imread(str(path))
            size = (img.shape[1], img.shape[0])
        boxes, classes = read_labels(root / "labels" / f"{path.stem}.txt", *size)
        out.append(LabelledImage(path, size[0], size[1], boxes, classes))
    return out


def _image_size(path: Path) -> tuple[int, int] | None:
    meta = path.parent.parent / "meta.json"
    if meta.is_file():
        info = json.loads(meta.read_text())
        if "width_px" in info and "height_px" in info:
            return int(info["width_px"]), int(info["height_px"])
    return None


def average_precision(tp: np.ndarray, scores: np.ndarray, n_labels: int) -> float:
    """Area under the precision envelope over recall (all points), for detections flagged
    true/false positive with their scores, against ``n_labels`` labelled objects."""
    if n_labels == 0:
        return float("nan")
    if tp.size == 0:
        return 0.0
    order = np.argsort(-scores, kind="stable")
    hits = np.cumsum(tp[order])
    recall = hits / n_labels
    precision = hits / np.arange(1, tp.size + 1)
    r = np.concatenate([[0.0], recall, [recall[-1]]])
    p = np.concatenate([[1.0], precision, [0.0]])
    p = np.maximum.accumulate(p[::-1])[::-1]
    steps = np.nonzero(r[1:] != r[:-1])[0]
    return float(np.sum((r[steps + 1] - r[steps]) * p[steps + 1]))


def match_class_aware(
    det_boxes: np.ndarray,
    det_scores: np.ndarray,
    det_classes: np.ndarray,
    gt_boxes: np.ndarray,
    gt_classes: np.ndarray,
    iou: float = MATCH_IOU,
) -> np.ndarray:
    """True-positive flags of detections: best score first, each takes the unclaimed label of
    its class it overlaps most, if by at least ``iou``."""
    tp = np.zeros(len(det_scores), dtype=bool)
    if len(det_scores) == 0 or len(gt_classes) == 0:
        return tp
    overlaps = box_iou(det_boxes, gt_boxes)
    overlaps[det_classes[:, None] != gt_classes[None, :]] = 0.0
    claimed = np.zeros(len(gt_classes), dtype=bool)
    for i in np.argsort(-det_scores, kind="stable"):
        cand = np.where(claimed, 0.0, overlaps[i])
        j = int(np.argmax(cand))
        if cand[j] >= iou:
            tp[i] = True
            claimed[j] = True
    return tp


def confusion_update(
    matrix: np.ndarray,
    det_boxes: np.ndarray,
    det_classes: np.ndarray,
    gt_boxes: np.ndarray,
    gt_classes: np.ndarray,
    iou: float = MATCH_IOU,
) -> None:
    """Add one image to a confusion matrix: pairs by overlap regardless of class (largest
    first), unpaired labels count as missed and unpaired detections as background."""
    nc = matrix.shape[0] - 1
    paired_det: set[int] = set()
    paired_gt: set[int] = set()
    if len(det_classes) and len(gt_classes):
        overlaps = box_iou(det_boxes, gt_boxes)
        for flat in np.argsort(-overlaps, axis=None, kind="stable"):
            i, j = divmod(int(flat), overlaps.shape[1])
            if overlaps[i, j] < iou:
                break
            if i in paired_det or j in paired_gt:
                continue
            paired_det.add(i)
            paired_gt.add(j)
            matrix[int(gt_classes[j]), int(det_classes[i])] += 1
    for j, c in enumerate(gt_classes):
        if j not in paired_gt:
            matrix[int(c), nc] += 1
    for i, c in enumerate(det_classes):
        if i not in paired_det:
            matrix[nc, int(c)] += 1


def score_detections(
    results: Sequence[tuple[LabelledImage, Sequence[Detection]]],
    class_names: Sequence[str] = CLASS_NAMES,
    conf: float = 0.5,
) -> EvalReport:
    """Score detections (found with a low threshold, so the AP sees the whole ranking) against
    labels; precision, recall and the confusion matrix use only those scoring ``conf`` or more."""
    nc = len(class_names)
    index = {name: i for i, name in enumerate(class_names)}
    all_tp: list[list[bool]] = [[] for _ in range(nc)]
    all_scores: list[list[float]] = [[] for _ in range(nc)]
    n_labels = np.zeros(nc, dtype=int)
    op_tp = np.zeros(nc, dtype=int)
    op_det = np.zeros(nc, dtype=int)
    confusion = np.zeros((nc + 1, nc + 1), dtype=np.int64)
    for item, dets in results:
        boxes = np.asarray([d.box_px for d in dets], dtype=float).reshape(-1, 4)
        scores = np.asarray([d.score for d in dets], dtype=float)
        classes = np.asarray([index[d.class_name] for d in dets], dtype=np.int64)
        tp = match_class_aware(boxes, scores, classes, item.boxes_xyxy, item.classes)
        for c in range(nc):
            mine = classes == c
            all_tp[c].extend(tp[mine].tolist())
            all_scores[c].extend(scores[mine].tolist())
        n_labels += np.bincount(item.classes, minlength=nc)[:nc]
        keep = scores >= conf
        op = match_class_aware(
            boxes[keep], scores[keep], classes[keep], item.boxes_xyxy, item.classes
        )
        op_tp += np.bincount(classes[keep][op], minlength=nc)[:nc]
        op_det += np.bincount(classes[keep], minlength=nc)[:nc]
        confusion_update(confusion, boxes[keep], classes[keep], item.boxes_xyxy, item.classes)
    per_class = {}
    aps = []
    for c, name in enumerate(class_names):
        ap = average_precision(
            np.asarray(all_tp[c], dtype=float), np.asarray(all_scores[c]), int(n_labels[c])
        )
        if n_labels[c] > 0:
            aps.append(ap)
        per_class[name] = ClassScore(
            ap50=0.0 if np.isnan(ap) else ap,
            precision=float(op_tp[c] / op_det[c]) if op_det[c] else 0.0,
            recall=float(op_tp[c] / n_labels[c]) if n_labels[c] else 0.0,
            labels=int(n_labels[c]),
            detections=int(op_det[c]),
        )
    return EvalReport(
        map50=float(np.mean(aps)) if aps else 0.0,
        per_class=per_class,
        confusion=confusion,
        class_names=tuple(class_names),
        conf=float(conf),
        images=len(results),
    )


def evaluate_model(
    model_path: str | Path,
    data_dir: str | Path,
    conf: float = 0.5,
    iou: float = 0.4,
    limit: int | None = None,
) -> EvalReport:
    """Run an ONNX model over a labelled set and score it."""
    import cv2

    from selfdrive.io.onnx import OnnxDetector

    items = load_set(data_dir)[:limit]
    detector = OnnxDetector(model_path, conf=0.001, iou=iou, max_det=100)
    results = []
    for item in items:
        image = cv2.imread(str(item.image_path), cv2.IMREAD_COLOR)
        results.append((item, detector.detect(image)))
    return score_detections(results, detector.class_names, conf=conf)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Score an ONNX detector on a labelled set.")
    parser.add_argument("--model", required=True, help="the .onnx model")
    parser.add_argument("--data", required=True, help="a folder written by selfdrive.train.dataset")
    parser.add_argument("--conf", type=float, default=0.5, help="operating threshold for P/R")
    parser.add_argument("--iou", type=float, default=0.4, help="NMS IoU threshold")
    parser.add_argument("--limit", type=int, default=None, help="score only the first N images")
    parser.add_argument("--json", default=None, help="also write the report here as JSON")
    args = parser.parse_args(argv)
    report = evaluate_model(args.model, args.data, conf=args.conf, iou=args.iou, limit=args.limit)
    print(report.table())
    text = json.dumps(report.as_dict(), indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    else:
        sys.stdout.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
