"""selfdrive evaluate on a small rendered set with the shipped model, and on bad input."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from click.testing import CliRunner

from selfdrive.cli import main
from selfdrive.train.dataset import DatasetConfig, generate


@pytest.fixture(scope="module")
def rendered_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("photos")
    generate(out, DatasetConfig(count=8, seed=5, mission_fraction=1.0, generated_fraction=0.0, views_per_world=8),
             log=None)
    return out


def test_evaluate_prints_the_maps_per_class_scores_and_a_confusion_matrix(rendered_set, tmp_path):
    out = tmp_path / "eval"
    result = CliRunner().invoke(main, ["evaluate", "--data", str(rendered_set), "--conf", "0.5", "--out", str(out)])
    assert result.exit_code == 0, result.output
    text = result.output
    assert "8 images of" in text and "letterbox pad 128" in text
    assert "mAP@0.5 = " in text and "mAP@0.5:0.95 = " in text
    assert "confusion at the conf above" in text and "no object" in text
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["images"] == 8 and metrics["class_names"][0] == "go"
    assert 0.0 <= metrics["map50_95"] <= metrics["map50"] <= 1.0
    labels = sum(json.loads((rendered_set / "meta.json").read_text())["labels"].values())
    assert sum(c["labels"] for c in metrics["per_class"].values()) == labels
    counts = np.array(metrics["confusion"]["counts"])
    assert counts[:-1].sum() == labels  # every labelled object is either found or missed
    if metrics["worst"]:
        assert (out / "worst.png").is_file()


def test_the_same_numbers_come_from_the_training_module(rendered_set, tmp_path, capsys):
    from selfdrive.train.evaluate import main as train_main

    assert train_main(["--model", "src/selfdrive/models/signs.onnx", "--data", str(rendered_set),
                       "--json", str(tmp_path / "m.json")]) == 0
    cli = CliRunner().invoke(main, ["evaluate", "--data", str(rendered_set), "--conf", "0.5", "--out", str(tmp_path)])
    assert json.loads((tmp_path / "m.json").read_text())["map50"] == json.loads(
        (tmp_path / "metrics.json").read_text())["map50"]
    assert cli.exit_code == 0


def test_label_faults_are_one_warning_line_each_and_the_rest_is_scored(rendered_set, tmp_path):
    data = tmp_path / "faulty"
    shutil.copytree(rendered_set, data)
    (data / "labels" / "no_such_image.txt").write_text("0 0.5 0.5 0.1 0.1\n")
    first = sorted((data / "labels").glob("0*.txt"))[0]
    first.write_text(first.read_text() + "9 0.5 0.5 0.1 0.1\n")
    result = CliRunner().invoke(main, ["evaluate", "--data", str(data), "--conf", "0.5"])
    assert result.exit_code == 0, result.output
    warnings = [line for line in result.output.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 2
    assert "no_such_image.txt' has no image" in warnings[0]
    assert f"'{first}': class 9 (line" in warnings[1] and "beyond the 6 names" in warnings[1]
    assert "8 images of" in result.output


def _model_with_wrong_names(tmp_path):
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    image = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 84, 11])
    nodes = [
        helper.make_node("ReduceMax", ["images"], ["m"], keepdims=0),
        helper.make_node("Add", ["c", "m"], ["output0"]),
    ]
    const = numpy_helper.from_array(np.zeros((1, 84, 11), np.float32), "c")
    model = helper.make_model(helper.make_graph(nodes, "g", [image], [out], [const]),
                              opset_imports=[helper.make_opsetid("", 17)], ir_version=9)
    entry = model.metadata_props.add()
    entry.key, entry.value = "names", repr({i: f"c{i}" for i in range(80)})
    path = tmp_path / "wrong.onnx"
    onnx.save(model, str(path))
    return path


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (lambda tmp, data: ["--model", str(_model_with_wrong_names(tmp)), "--data", str(data)],
         r"metadata names 80 classes \(c0, .*\) but its output \[1, 84, 11\] is the YOLOv5 layout with 6"),
        (lambda tmp, data: ["--data", str(tmp / "missing")], "does not exist"),
        (lambda tmp, data: ["--data", str(data), "--names", "cat,dog"], "have no name in common"),
        (lambda tmp, data: ["--model", str(tmp / "none.onnx"), "--data", str(data)], "none.onnx' does not exist"),
    ],
)
def test_bad_input_is_one_error_line_and_exit_2(rendered_set, tmp_path, args, message):
    result = CliRunner().invoke(main, ["evaluate", *args(tmp_path, rendered_set)])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ")
    assert re.search(message, lines[0]), lines[0]
