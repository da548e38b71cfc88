"""perception/ and control/ stay pure: no device, model-runtime or ROS imports, no clock, no capture."""

from __future__ import annotations

import ast
import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import selfdrive.control
import selfdrive.perception

PURE_PACKAGES = (selfdrive.perception, selfdrive.control)
FORBIDDEN_MODULES = ("serial", "onnxruntime", "rospy", "rosbags", "torch")
FORBIDDEN_TEXT = ("VideoCapture", "time.time(", "time.monotonic(", "time.sleep(", "datetime.now")


def pure_modules() -> list[tuple[str, Path]]:
    found = []
    for pkg in PURE_PACKAGES:
        found.append((pkg.__name__, Path(pkg.__file__)))
        for info in pkgutil.walk_packages(pkg.__path__, prefix=pkg.__name__ + "."):
            spec = info.module_finder.find_spec(info.name)
            assert spec is not None and spec.origin is not None
            found.append((info.name, Path(spec.origin)))
    return found


MODULES = pure_modules()


def test_the_pure_packages_hold_the_modules_the_core_is_made_of():
    names = {name for name, _ in MODULES}
    expected = {
        "selfdrive.perception.lane",
        "selfdrive.control.pid",
        "selfdrive.control.kinematics",
        "selfdrive.control.maneuver",
        "selfdrive.control.signs",
        "selfdrive.control.driver",
    }
    assert expected <= names


def test_importing_every_pure_module_loads_no_device_model_or_ros_library():
    names = [name for name, _ in MODULES]
    code = (
        "import importlib, json, sys\n"
        f"for name in {names!r}:\n"
        "    importlib.import_module(name)\n"
        f"bad = sorted(m for m in {list(FORBIDDEN_MODULES)!r} if m in sys.modules)\n"
        "print(json.dumps({'forbidden': bad, 'cv2': 'cv2' in sys.modules}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False
    )
    assert out.returncode == 0, out.stderr
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert loaded["cv2"]  # the check does see what the modules import
    assert loaded["forbidden"] == []


def imported_modules(source: str) -> set[str]:
    """Every absolute module name a source file imports (``import a.b`` and ``from a.b import c``)."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def is_forbidden(module: str) -> bool:
    # the adapters live in selfdrive.io: the core must not reach for them either
    return any(module == m or module.startswith(m + ".") for m in (*FORBIDDEN_MODULES, "selfdrive.io"))


@pytest.mark.parametrize(("name", "path"), MODULES, ids=[n for n, _ in MODULES])
def test_pure_module_source_imports_nothing_forbidden(name, path):
    bad = sorted(m for m in imported_modules(path.read_text(encoding="utf-8")) if is_forbidden(m))
    assert not bad, f"{name} imports {bad}"


@pytest.mark.parametrize(("name", "path"), MODULES, ids=[n for n, _ in MODULES])
def test_pure_module_source_reads_no_clock_and_opens_no_camera(name, path):
    text = path.read_text(encoding="utf-8")
    found = [needle for needle in FORBIDDEN_TEXT if needle in text]
    assert not found, f"{name} uses {found}"


@pytest.mark.parametrize(
    ("source", "bad"),
    [
        ("import serial\n", ["serial"]),
        ("import serial.tools.list_ports as lp\n", ["serial.tools.list_ports"]),
        ("from onnxruntime import InferenceSession\n", ["onnxruntime"]),
        ("def f():\n    import rospy\n", ["rospy"]),
        ("from selfdrive.io.rrc import encode\n", ["selfdrive.io.rrc"]),
        ("import serializer\nfrom selfdrive.iot import x\nimport numpy\n", []),
        ("from . import pid\n", []),
    ],
)
def test_the_import_scan_catches_forbidden_imports_anywhere_in_a_module(source, bad):
    assert sorted(m for m in imported_modules(source) if is_forbidden(m)) == bad
