"""Fine-tuning: starting a training from a checkpoint or a SignNet ONNX export."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training needs PyTorch (pip install torch==2.13.0, the `train` extra)")
pytest.importorskip("onnx", reason="exporting to ONNX needs the onnx package")

import onnx  # noqa: E402

from selfdrive.errors import DetectorError  # noqa: E402
from selfdrive.train.dataset import DatasetConfig, generate  # noqa: E402
from selfdrive.train.export import export_onnx  # noqa: E402
from selfdrive.train.init import conv_order, load_init  # noqa: E402
from selfdrive.train.model import ConvBnAct, ExportedSignNet, SignNet, SignNetSpec  # noqa: E402
from selfdrive.train.train import TrainConfig, _save, train  # noqa: E402
from selfdrive.types import CLASS_NAMES  # noqa: E402

TINY = SignNetSpec(input_w_px=128, input_h_px=96, widths=(8, 8, 16, 16, 16))


def trained_looking(spec: SignNetSpec, seed: int = 0) -> SignNet:
    """A network whose batch norms are far from the identity, as after training."""
    torch.manual_seed(seed)
    net = SignNet(spec)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, ConvBnAct):
                c = m.bn.num_features
                m.bn.running_mean.copy_(torch.randn(c) * 0.3)
                m.bn.running_var.copy_(torch.rand(c) * 2 + 0.2)
                m.bn.weight.copy_(torch.rand(c) + 0.5)
                m.bn.bias.copy_(torch.randn(c) * 0.2)
    return net.eval()


def images(n: int, spec: SignNetSpec, seed: int = 1) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return torch.rand(n, 3, spec.input_h_px, spec.input_w_px, generator=gen)


@pytest.mark.parametrize("activation", ["silu", "relu"])
def test_an_onnx_export_loads_back_into_a_network_that_computes_the_same(tmp_path, activation):
    spec = dataclasses.replace(TINY, activation=activation)
    source = trained_looking(spec)
    path = export_onnx(source, tmp_path / "src.onnx")
    net = SignNet(spec)
    info = load_init(net, path, images(16, spec))
    assert info["kind"] == "onnx" and len(info["sha256"]) == 64
    x = images(3, spec, seed=7)  # not the calibration images
    with torch.no_grad():
        want = ExportedSignNet(source).eval()(x)
        got = ExportedSignNet(net).eval()(x)
    assert torch.allclose(got, want, atol=1e-3)


def test_training_mode_starts_where_the_file_is_on_the_calibration_images(tmp_path):
    # a batch norm in training mode normalises by the batch: with the measured statistics that
    # is a no-op on the calibration batch, so fine-tuning starts from the file's function
    source = trained_looking(TINY)
    calib = images(8, TINY)
    with torch.no_grad():
        want = source(calib)
    net = SignNet(TINY)
    load_init(net, export_onnx(source, tmp_path / "m.onnx"), calib)
    net.train()
    with torch.no_grad():
        got = net(calib)
    for a, b in zip(got, want, strict=True):
        assert torch.allclose(a, b, atol=2e-2)


def test_the_convolutions_are_listed_in_the_order_the_network_runs_them():
    net = SignNet(TINY)
    order = conv_order(net)
    assert len(order) == 27
    assert order[0] is net.stem[0].conv
    assert order[-2] is net.tail5.conv and order[-1] is net.heads[2]


def test_an_export_of_other_widths_is_refused_naming_the_convolution(tmp_path):
    path = export_onnx(trained_looking(TINY), tmp_path / "tiny.onnx")
    other = SignNet(SignNetSpec(input_w_px=128, input_h_px=96, widths=(8, 16, 16, 16, 16)))
    with pytest.raises(DetectorError, match=r"convolution \d+ has weights \[.*\] but the network's is"):
        load_init(other, path, images(2, TINY))


def test_an_export_of_the_other_activation_is_refused(tmp_path):
    path = export_onnx(trained_looking(dataclasses.replace(TINY, activation="relu")), tmp_path / "relu.onnx")
    with pytest.raises(DetectorError, match="is a relu network but the network to train uses silu; "
                                            "train with --activation relu"):
        load_init(SignNet(TINY), path, images(2, TINY))


def test_an_unknown_activation_is_refused():
    with pytest.raises(ValueError, match="activation 'gelu' is not one of"):
        SignNetSpec(activation="gelu")


def test_a_model_that_is_not_a_signnet_is_refused(tmp_path):
    path = export_onnx(trained_looking(TINY), tmp_path / "tiny.onnx")
    proto = onnx.load(str(path))
    node = next(n for n in proto.graph.node if n.op_type == "Conv")
    proto.graph.node.remove(node)  # one convolution fewer
    broken = tmp_path / "broken.onnx"
    onnx.save(proto, str(broken))
    with pytest.raises(DetectorError, match="has 26 convolutions but the network to train has 27"):
        load_init(SignNet(TINY), broken, images(2, TINY))


def test_a_checkpoint_of_another_spec_is_refused(tmp_path):
    other = SignNetSpec(input_w_px=160, input_h_px=128, widths=TINY.widths)
    _save(tmp_path / "other.pt", SignNet(other), other, CLASS_NAMES, {})
    with pytest.raises(DetectorError, match="train with the same --input, --widths and --activation"):
        load_init(SignNet(TINY), tmp_path / "other.pt", images(2, TINY))


def test_a_checkpoint_loads_its_weights(tmp_path):
    source = trained_looking(TINY, seed=3)
    _save(tmp_path / "a.pt", source, TINY, CLASS_NAMES, {})
    net = SignNet(TINY)
    assert load_init(net, tmp_path / "a.pt", images(2, TINY))["kind"] == "checkpoint"
    for (name, a), b in zip(source.state_dict().items(), net.state_dict().values(), strict=True):
        assert torch.equal(a, b), name


def test_a_missing_init_file_is_refused(tmp_path):
    with pytest.raises(DetectorError, match="do not exist"):
        load_init(SignNet(TINY), tmp_path / "none.onnx", images(2, TINY))


def test_a_training_from_an_export_records_it_in_the_model(tmp_path):
    data = tmp_path / "set"
    generate(data, DatasetConfig(count=4, seed=3, mission_fraction=0.5, generated_fraction=0.0,
                                 views_per_world=2), log=None)
    start = export_onnx(trained_looking(TINY), tmp_path / "start.onnx")
    out = tmp_path / "tuned.onnx"
    cfg = TrainConfig(data=(str(data),), out=str(out), workdir=str(tmp_path / "run"), epochs=1, batch=2,
                      max_iters=1, widths=TINY.widths, input_w_px=TINY.input_w_px, input_h_px=TINY.input_h_px,
                      warmup_iters=1, init=str(start))
    record = train(cfg, log=lambda _msg: None)
    assert record["init"]["path"] == str(start)
    meta = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    summary = json.loads(meta["train_record"])
    assert summary["init"]["kind"] == "onnx"
    assert summary["init"]["sha256"] == record["init"]["sha256"]
    assert np.isfinite(record["epochs"][0]["loss"])
