"""Batch runners: a whole EKF sequence in one jitted call, and many filters in parallel.

:func:`run_ekf` runs predict + pose update for every step (the paper's loop, with the
increments of each step and a pose measurement (x, y, theta) whose R is diagonal);
:func:`run_ekf_many` runs M independent filters at once with numba ``prange``, e.g. a
Monte-Carlo sweep over delta and R. Both call the same step kernels as
:class:`~mssr.fusion.ekf.DiffDriveEKF`.
"""

from __future__ import annotations

from typing import Literal, overload

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mssr._validate import check_choice, check_int, check_nonnegative, check_positive
from mssr.errors import ConfigurationError, MssrError
from mssr.fusion import kernels as _k
from mssr.fusion.ekf import check_covariance
from mssr.fusion.noise import gate_threshold
from mssr.kinematics.arrays import check_array
from mssr.kinematics.geometry import wrap_angles

__all__ = ["run_ekf", "run_ekf_many"]

FloatArray = NDArray[np.float64]


def _check_sequences(dr: FloatArray, dl: FloatArray, z: FloatArray, r: FloatArray) -> None:
    """One jitted pass over the inputs (stacked: dr, dl (F, N); z, r (F, N, 3))."""
    kind, f, k = _k.first_invalid(dr, dl, z, r)
    if kind == 0:
        return
    stacked = dr.shape[0] > 1 or z.shape[0] > 1 or r.shape[0] > 1 or dl.shape[0] > 1
    where = f"[{f}, {k}]" if stacked else f"[{k}]"
    if kind == 1:
        raise ConfigurationError(f"d_right{where} is not finite: {dr[f, k]!r}")
    if kind == 2:
        raise ConfigurationError(f"d_left{where} is not finite: {dl[f, k]!r}")
    if kind == 3:
        raise ConfigurationError(f"z{where} holds an infinite value: {z[f, k].tolist()!r}")
    raise ConfigurationError(
        f"r{where} must be positive finite variances where z has a measurement, "
        f"got {r[f, k].tolist()!r}"
    )


def _initial_state(x0: FloatArray, P0: FloatArray) -> FloatArray:
    s = np.zeros(_k.STATE_SIZE, dtype=np.float64)
    s[0:2] = x0[0:2]
    s[2] = wrap_angles(x0[2:3])[0]
    s[3:12] = P0.reshape(9)
    return s


# The two return shapes, in stub style (the implementation below documents the arguments).
# fmt: off
@overload
def run_ekf(x0: ArrayLike, P0: ArrayLike, d_right: ArrayLike, d_left: ArrayLike, z: ArrayLike,
            r: ArrayLike, *, wheelbase: float = ..., delta: float = ...,
            gate_probability: float | None = ..., gate_distance: float | None = ...,
            return_nis: Literal[False] = ..., out: tuple[FloatArray, FloatArray] | None = ...,
            ) -> tuple[FloatArray, FloatArray]: ...
@overload
def run_ekf(x0: ArrayLike, P0: ArrayLike, d_right: ArrayLike, d_left: ArrayLike, z: ArrayLike,
            r: ArrayLike, *, wheelbase: float = ..., delta: float = ...,
            gate_probability: float | None = ..., gate_distance: float | None = ...,
            return_nis: Literal[True], out: tuple[FloatArray, FloatArray] | None = ...,
            ) -> tuple[FloatArray, FloatArray, FloatArray]: ...
# fmt: on
def run_ekf(
    x0: ArrayLike,
    P0: ArrayLike,
    d_right: ArrayLike,
    d_left: ArrayLike,
    z: ArrayLike,
    r: ArrayLike,
    *,
    wheelbase: float = 0.6,
    delta: float = 0.01,
    gate_probability: float | None = None,
    gate_distance: float | None = None,
    return_nis: bool = False,
    out: tuple[FloatArray, FloatArray] | None = None,
) -> tuple[FloatArray, FloatArray] | tuple[FloatArray, FloatArray, FloatArray]:
    """Run the EKF over a whole sequence in one jitted call.

    Args:
        x0: initial state (x m, y m, theta rad).
        P0: initial 3x3 covariance, symmetric positive semi-definite.
        d_right, d_left: (N,) wheel increments per step, m.
        z: (N, 3) pose measurements (x m, y m, theta rad) after each step's predict; a row
            holding any NaN means no measurement at that step (predict only).
        r: (N, 3) the diagonal of R at each step (m^2, m^2, rad^2); ignored on rows without a
            measurement, otherwise positive and finite.
        wheelbase: L, m.
        delta: the input-noise factor of eq (12).
        gate_probability, gate_distance: optional gate on every update (see DiffDriveEKF).
        return_nis: also return the (N,) NIS of each step's update (NaN where none; an
            update whose NIS exceeds the gate was rejected).
        out: optional preallocated (xs, Ps), float64 C-contiguous (N, 3) and (N, 3, 3), to
            write into (saves allocating ~100 MB per 1e6 steps in repeated runs).

    Returns:
        xs (N, 3) and Ps (N, 3, 3): the state and covariance after each step
        [, nis (N,)].

    The sequence runs with the GIL released: other Python threads keep running, and must not
    change the input or ``out`` arrays until the call returns.

    Raises:
        ConfigurationError: bad shapes or values (nothing is run).
    """
    x0a = check_array(x0, "x0", ((3,),), finite=True)
    P0a = check_covariance("P0", P0, 3, definite=False)
    dr = check_array(d_right, "d_right", ((None,),))
    n = dr.shape[0]
    dl = check_array(d_left, "d_left", ((n,),))
    za = check_array(z, "z", ((n, 3),))
    ra = check_array(r, "r", ((n, 3),))
    L = check_positive(wheelbase, "wheelbase")
    d = check_nonnegative(delta, "delta")
    gate2 = gate_threshold(3, gate_probability, gate_distance)

    s = _initial_state(x0a, P0a)
    if out is None:
        xs = np.empty((n, 3), dtype=np.float64)
        Ps = np.empty((n, 3, 3), dtype=np.float64)
    else:
        xs, Ps = out
        for name, a, shape in (("out[0]", xs, (n, 3)), ("out[1]", Ps, (n, 3, 3))):
            if not (
                isinstance(a, np.ndarray)
                and a.dtype == np.float64
                and a.shape == shape
                and a.flags.c_contiguous
                and a.flags.writeable
            ):
                raise ConfigurationError(
                    f"{name} must be a writeable C-contiguous float64 array of shape {shape}"
                )
        # the caller's buffers stay untouched on bad input: check before running
        _check_sequences(dr[None], dl[None], za[None], ra[None])
    nis = np.empty(n if return_nis else 0, dtype=np.float64)
    # Fresh outputs: the kernel checks the inputs as it reads them (cheaper than a pass of
    # its own) and stops at the first bad step; the outputs are then dropped.
    if _k.run_sequence(s, dr, dl, za, ra, 1.0 / L, d, gate2, xs, Ps, nis) >= 0:
        _check_sequences(dr[None], dl[None], za[None], ra[None])  # raises, naming the value
        raise MssrError("run_sequence stopped on input that first_invalid accepts (a bug)")
    if return_nis:
        return xs, Ps, nis
    return xs, Ps


def run_ekf_many(
    x0: ArrayLike,
    P0: ArrayLike,
    d_right: ArrayLike,
    d_left: ArrayLike,
    z: ArrayLike,
    r: ArrayLike,
    *,
    wheelbase: float | ArrayLike = 0.6,
    delta: float | ArrayLike = 0.01,
    gate_probability: float | None = None,
    gate_distance: float | None = None,
    covariances: Literal["all", "final"] = "all",
    num_threads: int | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Run M independent filters (as :func:`run_ekf`) in parallel threads (numba prange).

    Each input either has a leading axis of length M (one value per filter) or not (shared
    by every filter): x0 (3,) | (M, 3); P0 (3, 3) | (M, 3, 3); d_right, d_left (N,) | (M, N);
    z, r (N, 3) | (M, N, 3); wheelbase, delta scalar | (M,). M is the largest leading axis
    given (1 when everything is shared). Shared inputs are not copied.

    Args:
        covariances: "all" keeps Ps (M, N, 3, 3); "final" keeps only the last, (M, 3, 3)
            (for long Monte-Carlo runs where (M, N, 3, 3) would not fit in memory).
        num_threads: threads to use (default: numba's current setting).

    Returns:
        xs (M, N, 3), Ps (M, N, 3, 3) or (M, 3, 3), nis (M, N).
    """
    x0a = check_array(x0, "x0", ((3,), (None, 3)), finite=True)
    P0a = check_array(P0, "P0", ((3, 3), (None, 3, 3)))
    dr = check_array(d_right, "d_right", ((None,), (None, None)))
    n = dr.shape[-1]
    dl = check_array(d_left, "d_left", ((n,), (None, n)))
    za = check_array(z, "z", ((n, 3), (None, n, 3)))
    ra = check_array(r, "r", ((n, 3), (None, n, 3)))
    La = check_array(wheelbase, "wheelbase", ((), (None,)))
    da = check_array(delta, "delta", ((), (None,)))
    per_filter = {
        name: a.shape[0]
        for name, a, nd in (
            ("x0", x0a, 2),
            ("P0", P0a, 3),
            ("d_right", dr, 2),
            ("d_left", dl, 2),
            ("z", za, 3),
            ("r", ra, 3),
            ("wheelbase", La, 1),
            ("delta", da, 1),
        )
        if a.ndim == nd
    }
    m = max(per_filter.values(), default=1)
    for name, count in per_filter.items():
        if count not in (1, m):
            raise ConfigurationError(
                f"{name} has {count} filters on its leading axis, others have {m}"
            )
    if m < 1:
        raise ConfigurationError("at least one filter is needed, got M = 0")
    check_choice(covariances, "covariances", ("all", "final"))

    dr = dr.reshape(-1, n)
    dl = dl.reshape(-1, n)
    za = za.reshape(-1, n, 3)
    ra = ra.reshape(-1, n, 3)
    _check_sequences(dr, dl, za, ra)
    La = La.reshape(-1)
    da = da.reshape(-1)
    if not np.all((La > 0) & np.isfinite(La)):
        raise ConfigurationError(f"wheelbase must be positive and finite, got {La.tolist()!r}")
    if not np.all((da >= 0) & np.isfinite(da)):
        raise ConfigurationError(f"delta must be >= 0 and finite, got {da.tolist()!r}")
    gate2 = gate_threshold(3, gate_probability, gate_distance)

    x0s = x0a.reshape(-1, 3)
    P0s = P0a.reshape(-1, 3, 3)
    n_init = max(x0s.shape[0], P0s.shape[0])
    s0 = np.empty((n_init, _k.STATE_SIZE), dtype=np.float64)
    for i in range(n_init):
        ix = i if x0s.shape[0] > 1 else 0
        ip = i if P0s.shape[0] > 1 else 0
        s0[i] = _initial_state(x0s[ix], check_covariance(f"P0[{ip}]", P0s[ip], 3, definite=False))

    xs = np.empty((m, n, 3), dtype=np.float64)
    Ps = np.empty((m, n if covariances == "all" else 1, 3, 3), dtype=np.float64)
    nis = np.empty((m, n), dtype=np.float64)
    args = (
        s0,
        dr,
        dl,
        za,
        ra,
        1.0 / La,
        da,
        gate2,
        xs,
        Ps,
        nis,
    )
    if num_threads is None:
        _k.run_many(*args)
    else:
        limit = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
        num_threads = check_int(num_threads, "num_threads", min=1, max=limit)
        previous = numba.get_num_threads()
        numba.set_num_threads(num_threads)
        try:
            _k.run_many(*args)
        finally:
            numba.set_num_threads(previous)
    if covariances == "final":
        return xs, Ps[:, 0], nis
    return xs, Ps, nis
