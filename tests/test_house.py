"""The house rules of the package, checked on its source and in fresh interpreters:

* no module reaches into another module's private names (``from mssr.x import _y``,
  ``x._y`` on an imported mssr module);
* the layers of docs/architecture.md: no module imports a layer above its own (any import,
  also inside a function or under ``TYPE_CHECKING``): ``sim/`` (the world, the simulated
  robot, the device simulators) imports none of the applications, ``record/`` imports
  neither ``sim/`` nor the experiment, and no library layer imports the experiment or the
  commands;
* codecs load only what they need: the NMEA and SICK codecs load neither pymodbus nor
  OpenCV, the board's register map does not load the MODBUS I/O stack, and ``mssr --help``
  and ``mssr gps decode`` do not load OpenCV;
* every simulator moves its time the one way (``advance(dt)``), every driver's ``stats`` is
  a frozen dataclass, every resource owner derives from :class:`mssr.resource.Resource`.
"""

from __future__ import annotations

import ast
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src" / "mssr"
FIXTURES = Path(__file__).resolve().parent / "fixtures"

#: modules whose leading underscore marks them as internal to the package, not to a module
PACKAGE_INTERNAL = {"mssr._validate"}


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_module(dotted: str) -> bool:
    """True for a module or package of the source tree (a package-private submodule such as
    ``mssr.drivers.sick_lms._kernels`` may be imported by its siblings)."""
    path = SRC.parent / Path(*dotted.split("."))
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


def _package_of(module: str, is_package: bool) -> str:
    return module if is_package else module.rpartition(".")[0]


def _private_reach_ins(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    me = _module_name(path)
    pkg = _package_of(me, path.name == "__init__.py")
    found: list[str] = []
    aliases: dict[str, str] = {}  # local name -> mssr module it names
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = pkg.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            if not base.startswith("mssr"):
                continue
            for alias in node.names:
                target = f"{base}.{alias.name}"
                if (
                    alias.name.startswith("_")
                    and not alias.name.startswith("__")
                    and target not in PACKAGE_INTERNAL
                    and not (base == pkg and _is_module(target))
                ):
                    found.append(f"{me}: from {base} import {alias.name}")
                aliases[alias.asname or alias.name] = target
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("mssr"):
                    aliases[alias.asname or alias.name.split(".")[0]] = alias.name
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in aliases
            and node.attr.startswith("_")
            and not node.attr.startswith("__")
        ):
            target = aliases[node.value.id]
            if target != me and f"{target}.{node.attr}" not in PACKAGE_INTERNAL:
                found.append(f"{me}: {node.value.id}.{node.attr} (of {target})")
    return found


def test_no_private_reach_in_across_modules() -> None:
    found = [hit for path in sorted(SRC.rglob("*.py")) for hit in _private_reach_ins(path)]
    assert found == []


#: the package's layers, bottom first (docs/architecture.md); a module may import its own
#: layer and the layers below it
LAYERS: tuple[frozenset[str], ...] = (
    frozenset({"mssr", "mssr.errors", "mssr._validate", "mssr.units", "mssr.resource",
               "mssr.timing", "mssr._lazy", "mssr.data"}),
    frozenset({"mssr.sensor", "mssr.transport", "mssr.messages"}),
    # devices, estimation and control (a driver uses the geodesy and the wheel geometry)
    frozenset({"mssr.drivers", "mssr.kinematics", "mssr.fusion", "mssr.perception",
               "mssr.control"}),
    frozenset({"mssr.sim"}),  # the world, the simulated robot, the device simulators
    frozenset({"mssr.robot", "mssr.record", "mssr.telecontrol"}),  # the applications
    frozenset({"mssr.experiment"}),  # the paper's experiment, on the runtime and recorder
    frozenset({"mssr.cli", "mssr.commands", "mssr.__main__"}),  # the programs
)
#: within a layer: unit -> the units of its own layer it must not import
PEERS_FORBIDDEN = {
    "mssr.record": {"mssr.telecontrol"},
    "mssr.robot": {"mssr.telecontrol"},
}
#: below its layer: unit -> lower units it must not import (the recorder records any
#: producer; it knows nothing of the simulators)
BELOW_FORBIDDEN = {"mssr.record": {"mssr.sim"}}


def _unit(module: str) -> str:
    """The layer unit of a module: ``mssr.x`` (its top-level subpackage or module)."""
    return ".".join(module.split(".")[:2])


def _layer_of(unit: str) -> int:
    """The layer of ``unit`` (a unit in no layer: test_every_unit_has_a_layer fails; it
    counts as the top here, so that its imports are not checked twice)."""
    return next((i for i, layer in enumerate(LAYERS) if unit in layer), len(LAYERS))


def _mssr_imports(path: Path, me: str) -> list[tuple[int, str]]:
    """(line, module) of every mssr module ``path`` (module ``me``) imports, anywhere in
    the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    pkg = _package_of(me, path.name == "__init__.py")
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = pkg.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            if base == "mssr":  # from mssr import x: the modules named
                out += [(node.lineno, f"mssr.{a.name}") for a in node.names
                        if _is_module(f"mssr.{a.name}")]
            elif base.startswith("mssr."):
                out.append((node.lineno, base))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.startswith("mssr")]
    return out


def _layer_violations(path: Path, module_name: str | None = None) -> list[str]:
    name = _module_name(path) if module_name is None else module_name
    me = _unit(name)
    mine = _layer_of(me)
    found = []
    for line, module in _mssr_imports(path, name):
        unit = _unit(module)
        theirs = _layer_of(unit)
        if (theirs > mine
                or (theirs == mine and unit in PEERS_FORBIDDEN.get(me, ()))
                or (theirs < mine and unit in BELOW_FORBIDDEN.get(me, ()))):
            found.append(f"{name}:{line}: {me} imports {module}")
    return found


def test_every_unit_has_a_layer() -> None:
    units = {_unit(_module_name(p)) for p in SRC.rglob("*.py")}
    assert units - set().union(*LAYERS) == set()


def test_no_module_imports_a_layer_above_its_own() -> None:
    found = [hit for path in sorted(SRC.rglob("*.py")) for hit in _layer_violations(path)]
    assert found == []


def test_the_layer_check_sees_lazy_and_type_checking_imports(tmp_path: Path) -> None:
    # the check itself: a simulator importing the runtime inside a function is caught
    fake = tmp_path / "probe.py"
    fake.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                    "    from mssr.record.writer import Recorder\n"
                    "def f():\n    from mssr.robot import loop\n")
    hits = _layer_violations(fake, "mssr.sim.probe")
    assert [h.split(": ", 1)[1] for h in hits] == [
        "mssr.sim imports mssr.record.writer", "mssr.sim imports mssr.robot"]


def _loaded_after(code: str) -> set[str]:
    probe = (
        f"{code}\nimport sys\n"
        "print(' '.join(m for m in ('pymodbus', 'cv2', 'mssr.drivers.modbus') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    ).stdout
    return set(out.split())


@pytest.mark.parametrize(
    ("code", "forbidden"),
    [
        ("import mssr.drivers.nmea", {"pymodbus", "cv2"}),
        ("import mssr.drivers.sick_lms", {"pymodbus", "cv2"}),
        ("import mssr.drivers.board.regmap", {"pymodbus", "mssr.drivers.modbus", "cv2"}),
        (
            "from mssr.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass",
            {"cv2", "pymodbus"},
        ),
    ],
)
def test_imports_load_only_what_they_need(code: str, forbidden: set[str]) -> None:
    assert _loaded_after(code) & forbidden == set()


def test_gps_decode_loads_no_opencv() -> None:
    log = FIXTURES / "gpsd" / "GPSmap-76S.log"
    code = (
        "import contextlib, io\nfrom mssr.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    main(['gps', 'decode', {str(log)!r}])"
    )
    assert "cv2" not in _loaded_after(code)


def _classes_in(module_names: list[str]) -> list[type]:
    import importlib
    import inspect

    out: list[type] = []
    for name in module_names:
        mod = importlib.import_module(name)
        out += [
            c for _, c in inspect.getmembers(mod, inspect.isclass) if c.__module__ == mod.__name__
        ]
    return out


SIM_MODULES = ["mssr.sim.board", "mssr.sim.lms", "mssr.sim.gps", "mssr.sim.cmps03"]


def test_simulators_move_time_one_way() -> None:
    from mssr.sim.base import SerialSimulator

    sims = [c for c in _classes_in(SIM_MODULES) if c.__name__.startswith("Simulated")]
    assert len(sims) >= 4
    for cls in sims:
        assert callable(getattr(cls, "advance", None)), cls
        for old in ("tick", "step"):
            assert not hasattr(cls, old), f"{cls.__name__}.{old} is still there"
    serial_sims = [c for c in sims if c.__name__ in ("SimulatedBoard", "SimulatedLms",
                                                     "SimulatedGps")]
    assert all(issubclass(c, SerialSimulator) for c in serial_sims)


def test_resource_owners_share_the_one_base() -> None:
    from mssr.drivers.board import DifferentialDrive, MssrBoard
    from mssr.drivers.i2c import I2cBusBase
    from mssr.drivers.modbus import ModbusRtuMaster
    from mssr.resource import Resource
    from mssr.sensor import SensorBase
    from mssr.transport import VirtualSerialPair

    for cls in (SensorBase, MssrBoard, DifferentialDrive, ModbusRtuMaster, VirtualSerialPair,
                I2cBusBase):
        assert issubclass(cls, Resource), cls
        for hand_written in ("__enter__", "__exit__", "__del__"):
            assert hand_written not in vars(cls) or cls is Resource, (cls, hand_written)


def test_stats_are_frozen_dataclasses() -> None:
    from mssr.drivers.modbus import ModbusRtuMaster
    from mssr.drivers.nmea import NmeaStreamDecoder
    from mssr.drivers.sick_lms import TelegramDecoder

    for obj in (NmeaStreamDecoder(), TelegramDecoder()):
        st = obj.stats
        assert dataclasses.is_dataclass(st), type(obj)
        assert type(st).__dataclass_params__.frozen, type(obj)  # type: ignore[attr-defined]
    stats_prop = ModbusRtuMaster.__dict__.get("stats")
    assert isinstance(stats_prop, property)
