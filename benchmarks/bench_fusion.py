"""Fusion benchmarks: the jitted EKF and odometry against FilterPy and a plain-numpy EKF.

Measured in one run, on the same model and the same inputs:

* ``run_ekf``: per-step time of the batch EKF (predict + pose update) over 1e6 steps;
* one ``DiffDriveEKF.predict`` + ``update_pose`` cycle called from Python;
* ``integrate_odometry``: per-step time over 1e6 steps;
* ``run_ekf_many``: many independent filters, with numba's thread count 1 and 2;
* baselines: FilterPy's ``ExtendedKalmanFilter`` and a plain-numpy EKF (per step), and a
  vectorised numpy odometry;
* warm-cache ``import mssr.fusion`` + the first EKF step, in a fresh interpreter.

Every time is the best of a few repeats (the least disturbed by the other processes on the
machine). Ratios compare each mssr figure with its baseline measured in this same run.

Run: ``python benchmarks/bench_fusion.py [--json] [--quick]`` or ``mssr bench fusion``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from mssr.kinematics import wrap_angle, wrap_angles

FloatArray = npt.NDArray[np.float64]

AREA = "fusion"
WHEELBASE = 0.6
DELTA = 0.01

# Targets on the project's 2-core machine (issue 3): (value, unit).
TARGETS = {
    "run_ekf_ns_per_step": 60.0,
    "python_cycle_us": 2.0,
    "odometry_ns_per_step": 15.0,
    "warm_import_first_step_s": 1.0,
}


def _inputs(n: int, seed: int = 0) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Wheel increments near the paper's speeds and pose measurements every step."""
    rng = np.random.default_rng(seed)
    d_right = 0.03 + 0.003 * rng.standard_normal(n)
    d_left = 0.025 + 0.003 * rng.standard_normal(n)
    z = np.empty((n, 3))
    z[:, 0] = rng.normal(0.0, 0.5, n)
    z[:, 1] = rng.normal(0.0, 0.5, n)
    z[:, 2] = rng.uniform(-math.pi, math.pi, n)
    r = np.empty((n, 3))
    r[:, 0] = r[:, 1] = 0.25
    r[:, 2] = 0.01
    return d_right, d_left, z, r


def _best2(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Best wall time and best CPU time of this thread over ``repeats`` calls, s.

    The CPU time (``time.thread_time``) leaves out the time other processes held the core,
    so on a shared machine it is the steadier figure for single-threaded code.
    """
    wall = cpu = math.inf
    for _ in range(repeats):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        fn()
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.thread_time() - c0)
    return wall, cpu


def _best(fn: Callable[[], object], repeats: int) -> float:
    """Best wall time of ``repeats`` calls, s."""
    return _best2(fn, repeats)[0]


def _timed(
    res: dict[str, Any], key: str, fn: Callable[[], object], repeats: int, scale: float
) -> None:
    """Store the best wall time as ``res[key]`` and the CPU time as ``res[key + '_cpu']``,
    both multiplied by ``scale`` (e.g. 1e9 / steps for ns per step)."""
    wall, cpu = _best2(fn, repeats)
    res[key] = wall * scale
    res[key + "_cpu"] = cpu * scale


# ----------------------------------------------------------------------------- baselines


class NumpyEKF:
    """The same EKF written the obvious way with numpy matrices (the baseline)."""

    def __init__(self, x0: FloatArray, P0: FloatArray) -> None:
        self.x = np.array(x0, dtype=np.float64)
        self.P = np.array(P0, dtype=np.float64)
        self.eye = np.eye(3)

    def predict(self, dr: float, dl: float) -> None:
        L = WHEELBASE
        ds = 0.5 * (dr + dl)
        dth = (dr - dl) / L
        phi = self.x[2] + 0.5 * dth
        c, s = math.cos(phi), math.sin(phi)
        A = np.array([[1.0, 0.0, -ds * s], [0.0, 1.0, ds * c], [0.0, 0.0, 1.0]])
        W = np.array(
            [
                [0.5 * c - ds * s / (2 * L), 0.5 * c + ds * s / (2 * L)],
                [0.5 * s + ds * c / (2 * L), 0.5 * s - ds * c / (2 * L)],
                [1.0 / L, -1.0 / L],
            ]
        )
        Q = np.diag([DELTA * dr * dr, DELTA * dl * dl])
        self.x = np.array([self.x[0] + ds * c, self.x[1] + ds * s, wrap_angle(self.x[2] + dth)])
        self.P = A @ self.P @ A.T + W @ Q @ W.T

    def update_pose(self, z: FloatArray, R: FloatArray) -> None:
        y = z - self.x
        y[2] = wrap_angle(y[2])
        S = self.P + R
        K = self.P @ np.linalg.inv(S)
        self.x = self.x + K @ y
        self.x[2] = wrap_angle(self.x[2])
        IK = self.eye - K
        self.P = IK @ self.P @ IK.T + K @ R @ K.T


def _filterpy_ekf(x0: FloatArray, P0: FloatArray) -> Any:
    """FilterPy's ExtendedKalmanFilter set up with the same model (None if not installed)."""
    try:
        from filterpy.kalman import ExtendedKalmanFilter
    except ImportError:
        return None

    class DiffDriveFilterPy(ExtendedKalmanFilter):  # type: ignore[misc]
        def predict_diffdrive(self, dr: float, dl: float) -> None:
            L = WHEELBASE
            ds = 0.5 * (dr + dl)
            dth = (dr - dl) / L
            phi = self.x[2, 0] + 0.5 * dth
            c, s = math.cos(phi), math.sin(phi)
            self.F = np.array([[1.0, 0.0, -ds * s], [0.0, 1.0, ds * c], [0.0, 0.0, 1.0]])
            W = np.array(
                [
                    [0.5 * c - ds * s / (2 * L), 0.5 * c + ds * s / (2 * L)],
                    [0.5 * s + ds * c / (2 * L), 0.5 * s - ds * c / (2 * L)],
                    [1.0 / L, -1.0 / L],
                ]
            )
            self.Q = W @ np.diag([DELTA * dr * dr, DELTA * dl * dl]) @ W.T
            self._u = (ds * c, ds * s, dth)
            self.predict()

        def predict_x(self, u: Any = 0) -> None:
            dx, dy, dth = self._u
            self.x = np.array([[self.x[0, 0] + dx], [self.x[1, 0] + dy],
                               [wrap_angle(self.x[2, 0] + dth)]])

    f = DiffDriveFilterPy(dim_x=3, dim_z=3)
    f.x = np.array(x0, dtype=np.float64).reshape(3, 1)
    f.P = np.array(P0, dtype=np.float64)
    return f


def _filterpy_update(f: Any, z: FloatArray, R: FloatArray) -> None:
    eye = np.eye(3)

    def residual(a: FloatArray, b: FloatArray) -> FloatArray:
        y = a - b
        y[2, 0] = wrap_angle(float(y[2, 0]))
        return y

    f.update(z.reshape(3, 1), lambda x: eye, lambda x: x, R=R, residual=residual)
    f.x[2, 0] = wrap_angle(float(f.x[2, 0]))


def _numpy_odometry(pose0: FloatArray, dr: FloatArray, dl: FloatArray) -> FloatArray:
    """Vectorised midpoint odometry (cumulative sums), the fastest plain-numpy form."""
    ds = 0.5 * (dr + dl)
    dth = (dr - dl) / WHEELBASE
    th_after = pose0[2] + np.cumsum(dth)
    phi = th_after - 0.5 * dth
    out = np.empty((dr.shape[0], 3))
    out[:, 0] = pose0[0] + np.cumsum(ds * np.cos(phi))
    out[:, 1] = pose0[1] + np.cumsum(ds * np.sin(phi))
    out[:, 2] = wrap_angles(th_after)
    return out


# ----------------------------------------------------------------------------- measurements


_COLD_SNIPPET = """
import time
t0 = time.perf_counter()
import numpy as np
from mssr.fusion import DiffDriveEKF
ekf = DiffDriveEKF()
ekf.predict(0.03, 0.029)
ekf.update_pose(np.array([0.03, 0.0, 0.0]), np.diag([0.25, 0.25, 0.01]))
print(time.perf_counter() - t0)
"""


def _fresh_import(repeats: int) -> tuple[float, float]:
    """(in-process s, whole-interpreter s) of import + first step, warm numba cache."""
    env = dict(os.environ)
    env.pop("NUMBA_DISABLE_JIT", None)
    cmd = [sys.executable, "-c", _COLD_SNIPPET]
    subprocess.run(cmd, check=True, capture_output=True, env=env)  # fills the numba cache
    inner, outer = math.inf, math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
        outer = min(outer, time.perf_counter() - t0)
        inner = min(inner, float(out.stdout.strip().splitlines()[-1]))
    return inner, outer


def measure(*, quick: bool = False) -> dict[str, Any]:
    """Run every measurement; returns a dict of raw results (times in s unless named)."""
    import numba

    from mssr.fusion import DiffDriveEKF, run_ekf, run_ekf_many
    from mssr.kinematics import integrate_odometry

    n_big = 200_000 if quick else 1_000_000
    n_py = 20_000 if quick else 100_000
    n_base = 2_000 if quick else 10_000
    reps = 3 if quick else 5
    res: dict[str, Any] = {"quick": quick, "steps": n_big}

    x0 = np.zeros(3)
    P0 = np.diag([1e-4, 1e-4, 1e-4])
    dr, dl, z, r = _inputs(n_big)

    # run_ekf over the whole sequence in one jitted call (compile first, then time).
    run_ekf(x0, P0, dr[:10], dl[:10], z[:10], r[:10], wheelbase=WHEELBASE, delta=DELTA)
    _timed(res, "run_ekf_ns_per_step",
           lambda: run_ekf(x0, P0, dr, dl, z, r, wheelbase=WHEELBASE, delta=DELTA), reps,
           1e9 / n_big)
    buffers = (np.empty((n_big, 3)), np.empty((n_big, 3, 3)))
    _timed(res, "run_ekf_out_ns_per_step",
           lambda: run_ekf(x0, P0, dr, dl, z, r, wheelbase=WHEELBASE, delta=DELTA,
                           out=buffers),
           reps, 1e9 / n_big)

    # One predict + update_pose cycle from Python.
    ekf = DiffDriveEKF(wheelbase=WHEELBASE, delta=DELTA, x0=x0, P0=P0)
    Rm = [np.diag(row) for row in r[:n_py]]
    zs = [np.ascontiguousarray(row) for row in z[:n_py]]
    drl = dr[:n_py].tolist()
    dll = dl[:n_py].tolist()

    def cycles() -> None:
        for k in range(n_py):
            ekf.predict(drl[k], dll[k])
            ekf.update_pose(zs[k], Rm[k])

    cycles()
    _timed(res, "python_cycle_us", cycles, reps, 1e6 / n_py)

    def predicts() -> None:
        for k in range(n_py):
            ekf.predict(drl[k], dll[k])

    _timed(res, "python_predict_us", predicts, reps, 1e6 / n_py)

    # Baselines: plain numpy and FilterPy, per step, on the same inputs.
    base = NumpyEKF(x0, P0)

    def numpy_cycles() -> None:
        for k in range(n_base):
            base.predict(drl[k], dll[k])
            base.update_pose(zs[k], Rm[k])

    _timed(res, "numpy_cycle_us", numpy_cycles, max(1, reps - 2), 1e6 / n_base)
    fp = _filterpy_ekf(x0, P0)
    if fp is not None:

        def filterpy_cycles() -> None:
            for k in range(n_base):
                fp.predict_diffdrive(drl[k], dll[k])
                _filterpy_update(fp, zs[k], Rm[k])

        _timed(res, "filterpy_cycle_us", filterpy_cycles, max(1, reps - 2), 1e6 / n_base)

    # Parity on the same inputs: the three implementations agree.
    m = 2_000
    xs, _ = run_ekf(x0, P0, dr[:m], dl[:m], z[:m], r[:m], wheelbase=WHEELBASE, delta=DELTA)
    ref = NumpyEKF(x0, P0)
    for k in range(m):
        ref.predict(drl[k], dll[k])
        ref.update_pose(zs[k], Rm[k])
    res["parity_numpy_max_abs"] = float(np.max(np.abs(xs[-1] - ref.x)))
    fp2 = _filterpy_ekf(x0, P0)
    if fp2 is not None:
        for k in range(m):
            fp2.predict_diffdrive(drl[k], dll[k])
            _filterpy_update(fp2, zs[k], Rm[k])
        res["parity_filterpy_max_abs"] = float(np.max(np.abs(xs[-1] - fp2.x[:, 0])))

    # Odometry.
    integrate_odometry(x0, dr[:10], dl[:10], wheelbase=WHEELBASE)
    _timed(res, "odometry_ns_per_step",
           lambda: integrate_odometry(x0, dr, dl, wheelbase=WHEELBASE), reps, 1e9 / n_big)
    _timed(res, "numpy_odometry_ns_per_step", lambda: _numpy_odometry(x0, dr, dl), reps,
           1e9 / n_big)

    # Many filters in parallel: thread scaling.
    n_filters = 64 if quick else 128
    n_steps = 2_000 if quick else 10_000
    sdr, sdl = dr[:n_steps].copy(), dl[:n_steps].copy()
    sz, sr = z[:n_steps].copy(), r[:n_steps].copy()
    deltas = np.linspace(0.005, 0.02, n_filters)  # a Monte-Carlo sweep of delta

    def many(nt: int, d: FloatArray = deltas) -> object:
        return run_ekf_many(x0, P0, sdr, sdl, sz, sr, wheelbase=WHEELBASE, delta=d,
                            covariances="final", num_threads=nt)

    max_threads = min(2, numba.config.NUMBA_NUM_THREADS)
    scaling: dict[str, float] = {}
    many(1, deltas[:2])  # compile
    cpu_scaling: dict[str, float] = {}
    for nt in range(1, max_threads + 1):
        wall = cpu = math.inf
        for _ in range(reps):
            c0 = time.process_time()  # CPU time of every thread of the process
            t0 = time.perf_counter()
            many(nt)
            wall = min(wall, time.perf_counter() - t0)
            cpu = min(cpu, time.process_time() - c0)
        scaling[str(nt)] = wall / (n_filters * n_steps) * 1e9
        cpu_scaling[str(nt)] = cpu / (n_filters * n_steps) * 1e9
    res["run_ekf_many_cpu_ns_per_filter_step"] = cpu_scaling
    res["run_ekf_many_ns_per_filter_step"] = scaling
    res["run_ekf_many_filters"] = n_filters
    res["run_ekf_many_steps"] = n_steps

    # The odometry-calibrating 6-state filter against DiffDriveEKF: predict + landmark update
    # from Python (measured after everything above, so the rows above are unaffected).
    from mssr.fusion import CalibratingDiffDriveEKF as CalEKF

    n_lm = 20_000 if quick else 50_000
    z_lm = np.array([5.0, 0.1])
    r_lm = np.diag([0.01, 0.002])
    xy_lm = np.array([5.0, 1.0])
    for key, make in (
        ("python_landmark_cycle_us", lambda: DiffDriveEKF(WHEELBASE, DELTA, x0, P0)),
        ("calibrating_landmark_cycle_us", lambda: CalEKF(WHEELBASE, DELTA, x0, P0)),
    ):
        filt = make()

        def lm_cycles(f: Any = filt) -> None:
            for k in range(n_lm):
                f.predict(drl[k], dll[k])
                f.update_landmark(z_lm, r_lm, xy_lm)

        lm_cycles()
        _timed(res, key, lm_cycles, reps, 1e6 / n_lm)

    # predict with a per-step input covariance Q (the MRCLAM replay's pattern): a float64
    # array takes the closed-form 2x2 check; the same Q as nested lists takes the general
    # one (eigenvalues), the baseline.
    q_arrays = [np.array([[1e-4 + 1e-6 * k, 1e-5], [1e-5, 2e-4]]) for k in range(n_py)]
    q_lists = [q.tolist() for q in q_arrays]
    for key, qs in (("python_predict_q_us", q_arrays), ("python_predict_q_list_us", q_lists)):
        qf = DiffDriveEKF(WHEELBASE, DELTA, x0, P0)

        def q_predicts(f: Any = qf, qs: Any = qs) -> None:
            for k in range(n_py):
                f.predict(drl[k], dll[k], Q=qs[k])

        q_predicts()
        _timed(res, key, q_predicts, reps, 1e6 / n_py)

    inner, outer = _fresh_import(2 if quick else 3)
    res["warm_import_first_step_s"] = inner
    res["warm_interpreter_import_first_step_s"] = outer
    res["machine"] = {
        "load_average_1min": os.getloadavg()[0],
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "cpus": os.cpu_count(),
    }
    return res


def table(res: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows from :func:`measure`'s results.

    Each row: ``name``, ``value`` (best wall time), ``cpu`` (best CPU time of the calling
    thread, None where it does not apply), ``unit``, ``target``, ``meets_target`` (wall),
    ``meets_target_cpu``, ``baseline`` (the key compared with) and ``speedup_vs_baseline``
    (baseline / value, on CPU times when both have them, else wall times).
    """
    res = dict(res)
    for k in ("numpy_cycle_us", "filterpy_cycle_us"):  # per cycle in us -> ns per step
        for suffix in ("", "_cpu"):
            if k + suffix in res:
                res[k.replace("_us", "_ns") + suffix] = res[k + suffix] * 1e3
    rows: list[dict[str, Any]] = []

    def row(name: str, key: str, unit: str, baseline_key: str | None = None) -> None:
        if key not in res:
            return
        value = float(res[key])
        cpu = res.get(key + "_cpu")
        target = TARGETS.get(key)
        speedup = None
        if baseline_key and baseline_key in res:
            bcpu = res.get(baseline_key + "_cpu")
            if cpu is not None and bcpu is not None:
                speedup = float(bcpu) / float(cpu)
            else:
                speedup = float(res[baseline_key]) / value
        rows.append(
            {
                "name": name,
                "value": value,
                "cpu": None if cpu is None else float(cpu),
                "unit": unit,
                "target": target,
                "meets_target": None if target is None else value <= target,
                "meets_target_cpu": None if target is None or cpu is None else cpu <= target,
                "baseline": baseline_key,
                "speedup_vs_baseline": speedup,
            }
        )

    row("run_ekf per step (predict+pose update)", "run_ekf_ns_per_step", "ns", "numpy_cycle_ns")
    row("run_ekf per step vs FilterPy", "run_ekf_ns_per_step", "ns", "filterpy_cycle_ns")
    row("run_ekf with out= (no output allocation)", "run_ekf_out_ns_per_step", "ns",
        "run_ekf_ns_per_step")
    row("Python predict+update_pose cycle", "python_cycle_us", "us", "numpy_cycle_us")
    row("Python cycle vs FilterPy", "python_cycle_us", "us", "filterpy_cycle_us")
    row("Python predict alone", "python_predict_us", "us")
    row("Python predict with a Q array", "python_predict_q_us", "us", "python_predict_q_list_us")
    row("  same, Q as lists (general check, baseline)", "python_predict_q_list_us", "us")
    row("plain-numpy EKF cycle (baseline)", "numpy_cycle_us", "us")
    row("FilterPy EKF cycle (baseline)", "filterpy_cycle_us", "us")
    row("integrate_odometry per step", "odometry_ns_per_step", "ns",
        "numpy_odometry_ns_per_step")
    row("vectorised numpy odometry (baseline)", "numpy_odometry_ns_per_step", "ns")
    scaling = res.get("run_ekf_many_ns_per_filter_step", {})
    cpu_scaling = res.get("run_ekf_many_cpu_ns_per_filter_step", {})
    one = scaling.get("1")
    for nt, v in scaling.items():
        rows.append(
            {
                "name": f"run_ekf_many, {nt} thread(s), per filter-step",
                "value": v,
                "cpu": cpu_scaling.get(nt),
                "unit": "ns",
                "target": None,
                "meets_target": None,
                "meets_target_cpu": None,
                "baseline": "run_ekf_many 1 thread",
                "speedup_vs_baseline": None if one is None else one / v,
            }
        )
    row("warm-cache import + first EKF step (in process)", "warm_import_first_step_s", "s")
    row("  same, whole fresh interpreter", "warm_interpreter_import_first_step_s", "s")
    row("Python predict+update_landmark cycle", "python_landmark_cycle_us", "us")
    row("CalibratingDiffDriveEKF predict+update_landmark", "calibrating_landmark_cycle_us", "us",
        "python_landmark_cycle_us")
    return rows


def _ok(r: dict[str, Any]) -> str:
    if r["meets_target"] is None:
        return ""
    wall = "yes" if r["meets_target"] else "NO"
    if r["meets_target_cpu"] is None:
        return wall
    return f"{wall}/{'yes' if r['meets_target_cpu'] else 'NO'}"


def _footer(res: dict[str, Any]) -> list[str]:
    out = []
    for k in ("parity_numpy_max_abs", "parity_filterpy_max_abs"):
        if k in res:
            out.append(f"{k}: {res[k]:.3g} (final state after 2000 steps)")
    m = res.get("machine", {})
    if m:
        out.append(
            f"{m['cpus']} CPUs, load average {m['load_average_1min']:.2f} at the end "
            "(other processes share the machine: thread scaling needs an idle core); "
            f"numba {m['numba']}, numpy {m['numpy']}, Python {m['python']}"
        )
    return out


def format_table(rows: Sequence[dict[str, Any]], res: dict[str, Any]) -> str:
    """The rows as an aligned text table, with parity figures underneath."""
    out = [
        f"{'benchmark':48s}{'wall':>10s}{'cpu':>10s} {'unit':4s}{'target':>7s} "
        f"{'ok':8s}{'x base':>7s}"
    ]
    for r in rows:
        tgt = "" if r["target"] is None else f"{r['target']:g}"
        cpu = "" if r["cpu"] is None else f"{r['cpu']:10.3f}"
        sp = "" if r["speedup_vs_baseline"] is None else f"{r['speedup_vs_baseline']:.1f}"
        out.append(
            f"{r['name']:48s}{r['value']:10.3f}{cpu:>10s} {r['unit']:4s}{tgt:>7s} "
            f"{_ok(r):8s}{sp:>7s}"
        )
    out.append(
        "wall: best elapsed time; cpu: best CPU time of the thread (run_ekf_many: of all its "
        "threads),\nwhich leaves out the time other processes took; ok: target met on "
        "wall/cpu;\nx base: times faster than the row's baseline (same run, same inputs, on "
        "cpu times where both have them)."
    )
    return "\n".join(out + _footer(res))


def markdown_table(rows: Sequence[dict[str, Any]], res: dict[str, Any]) -> str:
    """The rows as a Markdown table (for docs/perf/fusion.md)."""
    out = [
        "| benchmark | wall | cpu | target | met (wall/cpu) | x faster than baseline |",
        "|---|---:|---:|---:|:---:|---:|",
    ]
    for r in rows:
        u = r["unit"]
        tgt = "" if r["target"] is None else f"{r['target']:g} {u}"
        cpu = "" if r["cpu"] is None else f"{r['cpu']:.3f} {u}"
        sp = "" if r["speedup_vs_baseline"] is None else f"{r['speedup_vs_baseline']:.1f}"
        base = f" (vs {r['baseline']})" if r["baseline"] and sp else ""
        out.append(
            f"| {r['name'].strip()} | {r['value']:.3f} {u} | {cpu} | {tgt} | {_ok(r)} | "
            f"{sp}{base} |"
        )
    out.append("")
    out.extend(_footer(res))
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    """Measure, print the table (or JSON with ``--json``); returns 0."""
    p = argparse.ArgumentParser(prog="bench_fusion", description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = p.parse_args(argv)
    res = measure(quick=args.quick)
    rows = table(res)
    if args.json:
        print(json.dumps({"area": AREA, "rows": rows, "raw": res}))
    elif args.markdown:
        print(markdown_table(rows, res))
    else:
        print(format_table(rows, res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
