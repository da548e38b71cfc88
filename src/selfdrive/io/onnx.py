"""Run a YOLO detection model from an ONNX file with onnxruntime.

Loads the standard exports as they are: YOLOv5 (``[1, N, 5 + nc]``), Ultralytics YOLOv8/11
(``[1, 4 + nc, N]``) and the model selfdrive ships (YOLOv5 layout). The layout is read from the
output shape, the input size from the model (dynamic axes fall back to ``input_size``, then to
the model's ``imgsz`` metadata, then to 640) and the class names from the model's ``names``
metadata when present. The numbers (letterbox, decoding, NMS) live in
:mod:`selfdrive.perception.yolo`; this module only touches images and the runtime.
"""

from __future__ import annotations

import ast
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from selfdrive.errors import DetectorError
from selfdrive.io.base import Closing
from selfdrive.perception.yolo import (
    Confidence,
    Layout,
    Letterbox,
    class_thresholds,
    classes_in_output,
    detect_layout,
    letterbox_params,
    postprocess,
)
from selfdrive.types import CLASS_NAMES, Detection

#: The path of the model that ships inside the package.
SHIPPED_MODEL_PATH = Path(__file__).resolve().parent.parent / "models" / "signs.onnx"

#: The grey the letterbox pads with (as YOLOv5 and the original detector do).
PAD_VALUE = 128

#: Short provider names a user may give, and the onnxruntime providers they stand for.
PROVIDER_ALIASES: dict[str, str] = {
    "cpu": "CPUExecutionProvider",
    "cuda": "CUDAExecutionProvider",
    "tensorrt": "TensorrtExecutionProvider",
    "trt": "TensorrtExecutionProvider",
    "openvino": "OpenVINOExecutionProvider",
    "coreml": "CoreMLExecutionProvider",
    "directml": "DmlExecutionProvider",
}

DEFAULT_INPUT_SIZE_PX = 640


def letterbox_image(image_bgr: np.ndarray, lb: Letterbox) -> np.ndarray:
    """Resize ``image_bgr`` as ``lb`` says and centre it on grey padding (uint8 HxWx3, BGR)."""
    if (image_bgr.shape[1], image_bgr.shape[0]) != (lb.resized_w_px, lb.resized_h_px):
        resized = cv2.resize(
            image_bgr, (lb.resized_w_px, lb.resized_h_px), interpolation=cv2.INTER_LINEAR
        )
    else:
        resized = image_bgr
    if (lb.resized_w_px, lb.resized_h_px) == (lb.dst_w_px, lb.dst_h_px):
        return np.ascontiguousarray(resized)
    canvas = np.full((lb.dst_h_px, lb.dst_w_px, 3), PAD_VALUE, dtype=np.uint8)
    canvas[
        lb.pad_y_px : lb.pad_y_px + lb.resized_h_px, lb.pad_x_px : lb.pad_x_px + lb.resized_w_px
    ] = resized
    return canvas


def to_input_tensor(letterboxed_bgr: np.ndarray, dtype: type = np.float32) -> np.ndarray:
    """A letterboxed BGR uint8 image as the network wants it: RGB, [0, 1], NCHW, batch of one."""
    rgb = letterboxed_bgr[:, :, ::-1].transpose(2, 0, 1)
    tensor = np.empty((1, *rgb.shape), dtype=dtype)
    np.multiply(rgb, np.asarray(1.0 / 255.0, dtype=dtype), out=tensor[0], casting="unsafe")
    return tensor


def parse_names(text: str) -> tuple[str, ...]:
    """Class names from a model's ``names`` metadata: ``{0: 'go', 1: 'right'}`` (Ultralytics),
    ``['go', 'right']`` or ``go,right``. Raises ``ValueError`` when it is none of these.
    """
    text = text.strip()
    if text[:1] in "{[(":
        value = ast.literal_eval(text)  # literals only: never runs code
        if isinstance(value, Mapping):
            keys = sorted(value)
            if keys != list(range(len(keys))):
                raise ValueError(f"class indices {keys} are not 0..{len(keys) - 1}")
            return tuple(str(value[k]) for k in keys)
        if isinstance(value, (list, tuple)):
            return tuple(str(v) for v in value)
        raise ValueError(f"names metadata is a {type(value).__name__}, not a dict or list")
    names = tuple(part.strip() for part in text.split(",") if part.strip())
    if not names:
        raise ValueError("names metadata is empty")
    return names


def resolve_providers(providers: Sequence[str] | str | None) -> list[str]:
    """onnxruntime provider names for ``providers`` (aliases such as ``cuda`` allowed), keeping
    only those this onnxruntime build has (with a warning for the others) and ending with CPU.
    """
    import onnxruntime as ort

    if providers is None:
        requested: list[str] = ["CPUExecutionProvider"]
    else:
        items = [providers] if isinstance(providers, str) else list(providers)
        requested = [PROVIDER_ALIASES.get(p.lower(), p) for p in items]
    available = set(ort.get_available_providers())
    chosen: list[str] = []
    for name in requested:
        if name in available:
            if name not in chosen:
                chosen.append(name)
        else:
            warnings.warn(
                f"ONNX runtime provider {name!r} is not available in this onnxruntime build "
                f"(it has {', '.join(sorted(available))}); falling back to CPUExecutionProvider.",
                RuntimeWarning,
                stacklevel=3,
            )
    if "CPUExecutionProvider" not in chosen:
        chosen.append("CPUExecutionProvider")
    return chosen


def _static_dim(dim: object) -> int | None:
    return int(dim) if isinstance(dim, int) and dim > 0 else None


class OnnxDetector(Closing):
    """A YOLO detector running an ONNX model on onnxruntime.

    ``conf`` is one threshold or a ``{class_name: threshold}`` map (with an optional
    ``"default"``); ``iou`` is the NMS overlap above which the weaker box of a class is dropped.
    ``providers`` lists onnxruntime providers (``"cpu"``, ``"cuda"``, ``"tensorrt"`` or full
    names), CPU when ``None``. ``input_size`` (pixels, an int or ``(width, height)``) is used
    only when the model's input has dynamic height/width.
    """

    def __init__(
        self,
        path: str | os.PathLike[str] = SHIPPED_MODEL_PATH,
        class_names: Sequence[str] | None = None,
        conf: Confidence = 0.5,
        iou: float = 0.4,
        providers: Sequence[str] | str | None = None,
        input_size: int | tuple[int, int] | None = None,
        intra_op_num_threads: int = 2,
        max_det: int = 100,
    ) -> None:
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise DetectorError(
                f"Detector model '{self.path}' does not exist; give the path of an .onnx file."
            )
        if not 0.0 <= iou <= 1.0:
            raise DetectorError(f"NMS IoU threshold {iou} must lie in [0, 1].")
        self.iou = float(iou)
        self.max_det = int(max_det)

        options = ort.SessionOptions()
        options.intra_op_num_threads = max(1, int(intra_op_num_threads))
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.log_severity_level = 3
        try:
            self._session = ort.InferenceSession(
                str(self.path), sess_options=options, providers=resolve_providers(providers)
            )
        except Exception as err:  # onnxruntime raises its own untyped errors
            first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err)
            raise DetectorError(
                f"Could not load '{self.path}' as an ONNX model ({first_line}); "
                "give a YOLOv5 or YOLOv8 .onnx export."
            ) from err

        inputs = self._session.get_inputs()
        if len(inputs) != 1:
            raise DetectorError(
                f"Model '{self.path}' has {len(inputs)} inputs; "
                "a YOLO detector has one image input."
            )
        self._input = inputs[0]
        self._input_dtype = np.float16 if self._input.type == "tensor(float16)" else np.float32
        if self._input.type not in ("tensor(float)", "tensor(float16)"):
            raise DetectorError(
                f"Model '{self.path}' input '{self._input.name}' is {self._input.type}; "
                "a YOLO detector takes a float image tensor."
            )
        shape = list(self._input.shape)
        channels = _static_dim(shape[1]) if len(shape) == 4 else None
        if len(shape) != 4 or (channels is not None and channels != 3):
            raise DetectorError(
                f"Model '{self.path}' input '{self._input.name}' has shape {shape}; "
                "a YOLO detector takes [1, 3, height, width]."
            )
        meta = self._session.get_modelmeta().custom_metadata_map
        self.input_size_px = self._input_size(shape, input_size, meta.get("imgsz"))

        # one run on a grey image tells the output shapes even when every axis is dynamic
        w_px, h_px = self.input_size_px
        probe = np.full((1, 3, h_px, w_px), PAD_VALUE / 255.0, dtype=self._input_dtype)
        try:
            outputs = self._session.run(None, {self._input.name: probe})
        except Exception as err:
            raise DetectorError(
                f"Model '{self.path}' failed on a {w_px}x{h_px} input ({str(err).strip()[:200]}); "
                "check the input size."
            ) from err
        names_from_meta = self._names_from_metadata(meta.get("names"), class_names)
        hint = names_from_meta or (tuple(class_names) if class_names is not None else None)
        self._output_index, self.layout = self._pick_output(
            [np.shape(o) for o in outputs], None if hint is None else len(hint)
        )
        nc = classes_in_output(np.shape(outputs[self._output_index]), self.layout)
        if hint is None:
            if nc != len(CLASS_NAMES):
                raise DetectorError(
                    f"Model '{self.path}' has {nc} classes and no names metadata; "
                    "give its class names in the config."
                )
            hint = CLASS_NAMES
        self.class_names: tuple[str, ...] = tuple(hint)
        self._thresholds = class_thresholds(conf, self.class_names)
        self.conf = conf
        self.providers: tuple[str, ...] = tuple(self._session.get_providers())

    def _input_size(
        self,
        shape: list[object],
        input_size: int | tuple[int, int] | None,
        imgsz_meta: str | None,
    ) -> tuple[int, int]:
        h_px, w_px = _static_dim(shape[2]), _static_dim(shape[3])
        fallback: tuple[int, int] = (DEFAULT_INPUT_SIZE_PX, DEFAULT_INPUT_SIZE_PX)
        if input_size is not None:
            if isinstance(input_size, int):
                fallback = (input_size, input_size)
            else:
                fallback = (int(input_size[0]), int(input_size[1]))
            if min(fallback) <= 0:
                raise DetectorError(f"Detector input size {input_size} must be positive.")
        elif imgsz_meta:
            try:
                value = ast.literal_eval(imgsz_meta)
                if isinstance(value, int):
                    fallback = (value, value)
                else:  # Ultralytics stores [height, width]
                    fallback = (int(value[1]), int(value[0]))
            except (ValueError, SyntaxError, TypeError, IndexError):
                pass
        return (w_px or fallback[0], h_px or fallback[1])

    def _names_from_metadata(
        self, text: str | None, class_names: Sequence[str] | None
    ) -> tuple[str, ...] | None:
        if not text:
            return None
        try:
            return parse_names(text)
        except (ValueError, SyntaxError) as err:
            if class_names is not None:
                return None
            raise DetectorError(
                f"Model '{self.path}' has unreadable names metadata {text[:80]!r} ({err}); "
                "give its class names in the config."
            ) from err

    def _pick_output(self, shapes: list[tuple[int, ...]], nc: int | None) -> tuple[int, Layout]:
        errors: list[str] = []
        for index, shape in enumerate(shapes):
            try:
                return index, detect_layout(shape, nc)
            except DetectorError:
                errors.append(str(list(shape)))
        for_nc = "" if nc is None else f" with {nc} classes"
        raise DetectorError(
            f"Model '{self.path}' output shapes {', '.join(errors)} fit neither the YOLOv5 layout "
            f"[1, N, 5+nc] nor the YOLOv8 layout [1, 4+nc, N]{for_nc}; export a YOLOv5 or YOLOv8 "
            "detection model, or give one class name per class."
        )

    def preprocess(self, image_bgr: np.ndarray) -> tuple[np.ndarray, Letterbox]:
        """The network input for ``image_bgr`` and the letterbox that produced it."""
        if not isinstance(image_bgr, np.ndarray) or image_bgr.dtype != np.uint8:
            kind = getattr(image_bgr, "dtype", type(image_bgr).__name__)
            raise DetectorError(f"Detector image is {kind}; give a BGR uint8 image.")
        if image_bgr.ndim != 3 or image_bgr.shape[2] != 3 or min(image_bgr.shape[:2]) == 0:
            raise DetectorError(
                f"Detector image has shape {list(image_bgr.shape)}; give a BGR image of shape "
                "[height, width, 3]."
            )
        h_px, w_px = image_bgr.shape[:2]
        lb = letterbox_params(w_px, h_px, *self.input_size_px)
        tensor = to_input_tensor(letterbox_image(image_bgr, lb), self._input_dtype)
        return tensor, lb

    def infer(self, tensor: np.ndarray) -> np.ndarray:
        """The raw output the detector decodes, for a prepared input tensor."""
        try:
            outputs = self._session.run(None, {self._input.name: tensor})
        except Exception as err:
            raise DetectorError(
                f"Model '{self.path}' failed to run ({str(err).strip()[:200]})."
            ) from err
        return np.asarray(outputs[self._output_index], dtype=np.float32)

    def detect(self, image_bgr: np.ndarray) -> tuple[Detection, ...]:
        """Every object found in ``image_bgr`` (BGR uint8), boxes in its pixels, best first."""
        tensor, lb = self.preprocess(image_bgr)
        return postprocess(
            self.infer(tensor),
            self.layout,
            lb,
            self.class_names,
            conf=self._thresholds,
            iou=self.iou,
            max_det=self.max_det,
        )

    def close(self) -> None:
        self._session = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        w_px, h_px = self.input_size_px
        return (
            f"OnnxDetector('{self.path}', layout={self.layout.value}, input={w_px}x{h_px}, "
            f"classes={list(self.class_names)})"
        )
