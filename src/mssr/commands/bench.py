"""``mssr bench [NAME ...] [--json] [--quick] [--data DIR] [--repeat N] [--args ARGS]``: run
the benchmark scripts of the source tree.

Benchmarks live in the repository's ``benchmarks/`` directory as ``bench_<area>.py`` files,
each with ``main(argv=None) -> int`` that prints a table (or, with ``--json``, one JSON
object). The directory is found next to the source tree (``<repo>/src/mssr`` ->
``<repo>/benchmarks``), else in the current directory, or given with ``--dir``.
``mssr bench`` runs every one; ``mssr bench fusion`` only ``bench_fusion.py``. With
``--json`` the output is one object mapping each area to its benchmark's JSON (plus
``"failed"``: the areas that exited non-zero or raised).

Options are forwarded: ``--quick``, ``--data DIR`` and ``--repeat N`` go to each benchmark
whose own ``--help`` lists them (the others run without, and a note says so; ``--quick``
becomes ``--repeat 1`` for a benchmark that has ``--repeat`` but no ``--quick``);
``--args "..."`` is split like a shell line and passed to every selected benchmark as is
(``mssr bench board --args "--polls 50"``). Benchmarks read the data they need from the
repository when ``../shared`` is absent, so every one runs in a plain clone.

Exit status 0 when every benchmark ran, whatever its figures: a missed target is reported in
its table, not an error. 1 when one failed (exited non-zero or raised); one failing
benchmark does not stop the others.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import os
import re
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import mssr
from mssr.commands._options import add_command
from mssr.errors import ConfigurationError

__all__ = [
    "accepted_options",
    "benchmark_argv",
    "find_benchmarks",
    "find_benchmarks_dir",
    "register",
    "run",
]


def register(sub: Any) -> None:
    """Add the ``bench`` subcommand."""
    p = add_command(sub, "bench")
    p.add_argument("names", nargs="*", metavar="NAME", help="areas to run (default: all)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true",
                   help="a smoke run: pass --quick to the benchmarks that take it")
    p.add_argument("--data", metavar="DIR",
                   help="data directory, passed as --data to the benchmarks that take it "
                        "(e.g. 'mssr bench nmea --data ../shared/data/gpsd')")
    p.add_argument("--repeat", type=int, metavar="N",
                   help="repeats per measurement, passed to the benchmarks that take it")
    p.add_argument("--args", default="", metavar="ARGS",
                   help="more options for every selected benchmark, as one quoted string")
    p.add_argument("--dir", metavar="DIR", help="the benchmarks directory")
    p.add_argument("--list", action="store_true", help="list the benchmarks found and stop")
    p.set_defaults(func=run)


def find_benchmarks_dir(explicit: str | None = None) -> Path:
    """The benchmarks directory: ``explicit``, next to the source tree, or in the cwd."""
    if explicit is not None:
        d = Path(explicit)
        if not d.is_dir():
            what = "is not a directory" if d.exists() else "does not exist"
            raise ConfigurationError(f"benchmarks directory {explicit!r} {what}")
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


def accepted_options(module: Any) -> set[str] | None:
    """The ``--options`` a benchmark's ``--help`` lists, or None when it has no usable help
    (then every option is passed and the benchmark decides)."""
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = _main(module, ["--help"], None)
    except Exception:
        return None
    text = out.getvalue() + err.getvalue()
    if rc != 0 or "usage:" not in text:
        return None
    return set(re.findall(r"(?<![\w-])(--[a-zA-Z][\w-]*)", text))


def benchmark_argv(
    area: str, module: Any, args: argparse.Namespace, extra: list[str]
) -> list[str]:
    """The command line for one benchmark: the forwarded options it accepts, then ``extra``."""
    wanted: list[tuple[str, list[str]]] = []
    if args.json:
        wanted.append(("--json", ["--json"]))
    known = accepted_options(module)
    if args.quick:
        if known is not None and "--quick" not in known and "--repeat" in known:
            if args.repeat is None:  # a smoke run of a benchmark without --quick: one round
                wanted.append(("--repeat", ["--repeat", "1"]))
        else:
            wanted.append(("--quick", ["--quick"]))
    if args.data is not None:
        wanted.append(("--data", ["--data", args.data]))
    if args.repeat is not None:
        wanted.append(("--repeat", ["--repeat", str(args.repeat)]))
    argv: list[str] = []
    for option, words in wanted:
        if known is None or option in known:
            argv.extend(words)
        elif option != "--quick":  # --quick is a hint; the others were asked for by name
            print(f"note: benchmark {area} takes no {option}; running it without",
                  file=sys.stderr)
    return [*argv, *extra]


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
    if args.repeat is not None and args.repeat < 1:
        raise ConfigurationError(f"--repeat must be >= 1, got {args.repeat}")
    if args.data is not None and not Path(args.data).is_dir():
        what = "is not a directory" if Path(args.data).exists() else "does not exist"
        raise ConfigurationError(f"--data {args.data!r} {what} (a directory of captures)")
    try:
        extra = shlex.split(args.args)
    except ValueError as exc:
        raise ConfigurationError(f"--args {args.args!r}: {exc}") from None
    combined: dict[str, Any] = {}
    failed: list[str] = []
    seconds: dict[str, float] = {}
    # Benchmarks import sibling helpers by plain name, as when run as scripts.
    sys.path.insert(0, os.fspath(directory))
    try:
        for area in names:
            if not args.json:
                print(f"== {area} ({available[area].name})", flush=True)
            buf = io.StringIO() if args.json else None
            t0 = time.perf_counter()
            try:
                module = _load(area, available[area])
                rc = _main(module, benchmark_argv(area, module, args, extra), buf)
            except Exception as exc:  # one broken benchmark must not stop the others
                rc = 1
                print(f"benchmark {area} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            seconds[area] = round(time.perf_counter() - t0, 2)
            if buf is not None:
                combined[area] = _parse_json(buf.getvalue())
            else:
                print(f"({area}: {seconds[area]:.1f} s)\n", flush=True)
            if rc != 0:
                failed.append(area)
                if not args.json:
                    print(f"benchmark {area} exited with status {rc}", file=sys.stderr)
    finally:
        with contextlib.suppress(ValueError):
            sys.path.remove(os.fspath(directory))
    if args.json:
        combined["seconds"] = seconds
    elif len(names) > 1:
        total = sum(seconds.values())
        print(f"{len(names) - len(failed)} of {len(names)} benchmarks ran in {total:.0f} s"
              + (f"; failed: {', '.join(failed)}" if failed else ""))
    if failed and args.json:
        combined["failed"] = failed
    status = 1 if failed else 0
    if args.json:
        print(json.dumps(combined))
    return status
