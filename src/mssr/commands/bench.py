"""``mssr bench [NAME ...] [--json]``: run the benchmark scripts of the source tree.

Benchmarks live in the repository's ``benchmarks/`` directory as ``bench_<area>.py`` files,
each with ``main(argv=None) -> int`` that prints a table (or, with ``--json``, one JSON
object). The directory is found next to the source tree (``<repo>/src/mssr`` ->
``<repo>/benchmarks``), else in the current directory, or given with ``--dir``.
``mssr bench`` runs every one; ``mssr bench fusion`` only ``bench_fusion.py``. With
``--json`` the output is one object mapping each area to its benchmark's JSON (plus
``"failed"``: the areas that exited non-zero or raised). ``--quick`` is passed on to the
benchmarks that accept it. One failing benchmark does not stop the others.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import os
import sys
from pathlib import Path
from typing import Any

import mssr
from mssr.errors import ConfigurationError

__all__ = ["find_benchmarks", "find_benchmarks_dir", "register", "run"]


def register(sub: Any) -> None:
    """Add the ``bench`` subcommand."""
    p: argparse.ArgumentParser = sub.add_parser(
        "bench", help="run the benchmarks (benchmarks/bench_*.py) and print their tables"
    )
    p.add_argument("names", nargs="*", metavar="NAME", help="areas to run (default: all)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="pass --quick to each benchmark")
    p.add_argument("--dir", metavar="DIR", help="the benchmarks directory")
    p.add_argument("--list", action="store_true", help="list the benchmarks found and stop")
    p.set_defaults(func=run)


def find_benchmarks_dir(explicit: str | None = None) -> Path:
    """The benchmarks directory: ``explicit``, next to the source tree, or in the cwd."""
    if explicit is not None:
        d = Path(explicit)
        if not d.is_dir():
            raise ConfigurationError(f"benchmarks directory {explicit!r} does not exist")
        return d
    here = Path(mssr.__file__).resolve().parent  # <repo>/src/mssr
    for d in (here.parent.parent / "benchmarks", Path.cwd() / "benchmarks"):
        if d.is_dir() and any(d.glob("bench_*.py")):
            return d
    raise ConfigurationError(
        f"no benchmarks directory with bench_*.py next to {here} or in {Path.cwd()}; "
        "pass --dir (benchmarks ship with the source tree, not the wheel)"
    )


def find_benchmarks(directory: Path) -> dict[str, Path]:
    """``{area: path}`` of every ``bench_<area>.py`` in ``directory``, sorted by area."""
    found = {p.stem[len("bench_") :]: p for p in directory.glob("bench_*.py") if p.is_file()}
    return dict(sorted(found.items()))


def _load(area: str, path: Path) -> Any:
    spec = importlib.util.spec_from_file_location(f"mssr_bench_{area}", path)
    if spec is None or spec.loader is None:  # pragma: no cover - a .py file always has one
        raise ConfigurationError(f"cannot load benchmark {str(path)!r}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
    except Exception:
        del sys.modules[spec.name]
        raise
    if not callable(getattr(module, "main", None)):
        raise ConfigurationError(f"benchmark {str(path)!r} has no main(argv) function")
    return module


def _parse_json(text: str) -> Any:
    """A benchmark's JSON output: the whole text (pretty-printed or not), else its last line
    (after progress lines); ``{"unparsed_output": text}`` when neither is JSON."""
    text = text.strip()
    if not text:
        return None
    for candidate in (text, text.splitlines()[-1]):
        try:
            return json.loads(candidate)
        except json.JSONDecodeError:
            continue
    return {"unparsed_output": text}


def _main(module: Any, argv: list[str], capture: io.StringIO | None) -> int:
    """``module.main(argv)``; an argparse exit becomes its status."""
    try:
        if capture is None:
            return int(module.main(argv) or 0)
        with contextlib.redirect_stdout(capture):
            return int(module.main(argv) or 0)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 1


def _call(module: Any, argv: list[str], *, quick: bool, capture: io.StringIO | None) -> int:
    """Run a benchmark; ``--quick`` is passed when asked, and dropped for a benchmark whose
    command line does not know it (argparse usage error, status 2)."""
    if quick:
        probe = io.StringIO()
        with contextlib.redirect_stderr(probe):
            rc = _main(module, [*argv, "--quick"], capture)
        if rc != 2 or "--quick" not in probe.getvalue():
            sys.stderr.write(probe.getvalue())
            return rc
        if capture is not None:
            capture.seek(0)
            capture.truncate()
    return _main(module, argv, capture)


def run(args: argparse.Namespace) -> int:
    """Run the selected benchmarks; returns 0, or 1 when one failed."""
    directory = find_benchmarks_dir(args.dir)
    available = find_benchmarks(directory)
    if args.list:
        for area, path in available.items():
            print(f"{area:16s}{path}")
        return 0
    names = list(args.names) or list(available)
    unknown = [n for n in names if n not in available]
    if unknown:
        raise ConfigurationError(
            f"no benchmark named {', '.join(map(repr, unknown))} in {directory} "
            f"(have: {', '.join(available) or 'none'})"
        )
    base_argv = ["--json"] if args.json else []
    combined: dict[str, Any] = {}
    failed: list[str] = []
    # Benchmarks import sibling helpers by plain name, as when run as scripts.
    sys.path.insert(0, os.fspath(directory))
    try:
        for area in names:
            if not args.json:
                print(f"== {area} ({available[area].name})", flush=True)
            buf = io.StringIO() if args.json else None
            try:
                module = _load(area, available[area])
                rc = _call(module, base_argv, quick=args.quick, capture=buf)
            except Exception as exc:  # one broken benchmark must not stop the others
                rc = 1
                print(f"benchmark {area} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            if buf is not None:
                combined[area] = _parse_json(buf.getvalue())
            else:
                print(flush=True)
            if rc != 0:
                failed.append(area)
                if not args.json:
                    print(f"benchmark {area} exited with status {rc}", file=sys.stderr)
    finally:
        with contextlib.suppress(ValueError):
            sys.path.remove(os.fspath(directory))
    if failed and args.json:
        combined["failed"] = failed
    status = 1 if failed else 0
    if args.json:
        print(json.dumps(combined))
    return status
