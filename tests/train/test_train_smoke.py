"""Training SignNet for a couple of iterations on a tiny rendered set, and exporting it."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training needs PyTorch (pip install torch==2.13.0, the `train` extra)")
pytest.importorskip("onnx", reason="exporting to ONNX needs the onnx package")

from selfdrive.io.onnx import OnnxDetector  # noqa: E402
from selfdrive.train.dataset import DatasetConfig, generate  # noqa: E402
from selfdrive.train.evaluate import load_set  # noqa: E402
from selfdrive.train.model import SignNet, SignNetSpec  # noqa: E402
from selfdrive.train.train import TrainConfig, assign, detection_loss, train  # noqa: E402
from selfdrive.types import CLASS_NAMES  # noqa: E402

TINY = SignNetSpec(input_w_px=128, input_h_px=96, widths=(8, 8, 16, 16, 16))


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny_set")
    generate(out, DatasetConfig(count=6, seed=3, mission_fraction=0.5, views_per_world=3), log=None)
    return out


def test_the_generator_writes_images_with_yolo_labels_inside_them(tiny_set):
    items = load_set(tiny_set)
    assert len(items) == 6
    meta = json.loads((tiny_set / "meta.json").read_text())
    assert meta["class_names"] == list(CLASS_NAMES)
    assert sum(meta["labels"].values()) == sum(len(i.classes) for i in items) > 0
    for item in items:
        assert (item.width_px, item.height_px) == (640, 480)
        if len(item.classes):  # labels keep 6 decimals of the normalised size: 0.01 px slack
            assert np.all(item.boxes_xyxy >= -0.01)
            assert np.all(item.boxes_xyxy[:, 2] <= 640.01)
            assert np.all(item.boxes_xyxy[:, 3] <= 480.01)
            assert np.all(item.classes < len(CLASS_NAMES))


def test_the_same_seed_renders_the_same_set(tmp_path):
    cfg = DatasetConfig(count=2, seed=11, mission_fraction=0.5, views_per_world=2)
    generate(tmp_path / "a", cfg, log=None)
    generate(tmp_path / "b", cfg, log=None)
    for name in ("000000", "000001"):
        for sub, ext in (("labels", "txt"), ("images", "jpg")):
            first = (tmp_path / "a" / sub / f"{name}.{ext}").read_bytes()
            assert first == (tmp_path / "b" / sub / f"{name}.{ext}").read_bytes()


def test_a_label_is_assigned_to_the_cell_holding_its_centre_and_two_neighbours():
    spec = SignNetSpec()  # 320x256: the stride-8 grid is 40 x 32 cells
    # the centre (83, 45) px is in cell (10, 5), in its left and lower half
    label = torch.tensor([[0.0, 2.0, 83.0, 45.0, 20.0, 20.0]])
    t_idx, b_idx, cells = assign(label, 0, spec)
    assert sorted(cells.tolist()) == sorted([5 * 40 + 10, 5 * 40 + 9, 6 * 40 + 10])
    assert t_idx.tolist() == [0, 0, 0] and b_idx.tolist() == [0, 0, 0]
    assert assign(label, 2, spec)[0].numel() == 0  # 20 px is too small for the stride-32 grid


def test_the_loss_falls_when_the_network_fits_one_batch():
    torch.manual_seed(0)
    net = SignNet(TINY)
    from selfdrive.train.model import make_grids

    grids = make_grids(TINY)
    x = torch.rand(2, 3, TINY.input_h_px, TINY.input_w_px)
    labels = torch.tensor([[0, 1, 40.0, 30.0, 24.0, 24.0], [1, 5, 64.0, 70.0, 90.0, 20.0]])
    opt = torch.optim.Adam(net.parameters(), 1e-2)
    losses = []
    for _ in range(15):
        loss, _ = detection_loss(net(x), labels, TINY, grids)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.7 * losses[0]


def test_two_iterations_of_training_export_a_model_the_adapter_runs(tiny_set, tmp_path):
    out = tmp_path / "tiny.onnx"
    cfg = TrainConfig(
        data=(str(tiny_set),),
        out=str(out),
        workdir=str(tmp_path / "run"),
        epochs=1,
        batch=3,
        max_iters=2,
        widths=TINY.widths,
        input_w_px=TINY.input_w_px,
        input_h_px=TINY.input_h_px,
        warmup_iters=1,
    )
    record = train(cfg, log=lambda _msg: None)
    assert record["epochs"][0]["iters"] == 2
    assert np.isfinite(record["epochs"][0]["loss"])
    det = OnnxDetector(out, conf=0.01)
    assert det.class_names == CLASS_NAMES
    assert det.input_size_px == (128, 96)
    assert det.layout == "v5"
    image = np.full((480, 640, 3), 90, np.uint8)
    for d in det.detect(image):
        assert d.class_name in CLASS_NAMES
        assert 0.0 <= d.box_px[0] <= d.box_px[2] <= 640.0
        assert 0.0 <= d.box_px[1] <= d.box_px[3] <= 480.0


def test_a_relu_network_trains_and_exports_a_relu_after_each_convolution_and_no_silu(tiny_set, tmp_path):
    import onnx

    out = tmp_path / "relu.onnx"
    cfg = TrainConfig(
        data=(str(tiny_set),), out=str(out), workdir=str(tmp_path / "run"), epochs=1, batch=3,
        max_iters=1, widths=TINY.widths, activation="relu", input_w_px=TINY.input_w_px,
        input_h_px=TINY.input_h_px, warmup_iters=1,
    )
    train(cfg, log=lambda _msg: None)
    proto = onnx.load(str(out))
    ops = [node.op_type for node in proto.graph.node]
    assert ops.count("Relu") == 24  # one after each convolution but the three heads
    assert ops.count("Sigmoid") == 9  # centre, size and scores of each grid's decoding, nothing else
    meta = {prop.key: prop.value for prop in proto.metadata_props}
    assert meta["activation"] == "relu"
