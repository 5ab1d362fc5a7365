"""Issue 17 items 7 and 8: every failing EKF call leaves the state as it was, and raises an
MssrError child naming the bad value; numpy scalars are ordinary numbers; finite but absurd
measurements are refused by the measurement bounds."""

from __future__ import annotations

import math
import sys
import warnings
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
import pytest

from mssr.errors import ConfigurationError, MssrError
from mssr.fusion import CalibratingDiffDriveEKF, DiffDriveEKF
from mssr.fusion.ekf import DEFAULT_MAX_ANGLE, DEFAULT_MAX_DISTANCE

Filter = DiffDriveEKF | CalibratingDiffDriveEKF
FILTERS = [DiffDriveEKF, CalibratingDiffDriveEKF]

R3 = np.diag([0.01, 0.02, 0.003])
R2 = np.diag([0.01, 0.002])
Z3 = np.array([1.1, 2.0, 0.3])
LM = np.array([6.0, 2.0])  # a landmark 5 m ahead of the robot at (1, 2)
HUGE = 10**400  # an int no float can hold
SINGULAR_S = np.eye(3) * 1e103  # positive definite, but det(P + R) overflows: S "singular"
SINGULAR_S2 = np.eye(2) * 1e200

# (label, method name, args, kwargs); every call must fail and change nothing.
BAD_NUMBERS: list[object] = [
    math.nan,
    math.inf,
    -math.inf,
    HUGE,
    "0.1",
    b"0.1",
    None,
    1 + 2j,
    True,
    np.bool_(False),
    np.array([0.1, 0.2]),
    [0.1],
]
BAD_GATES: list[dict[str, object]] = [
    {"gate_distance": "1"},
    {"gate_distance": -1.0},
    {"gate_distance": 0.0},
    {"gate_distance": math.nan},
    {"gate_distance": math.inf},
    {"gate_distance": HUGE},
    {"gate_distance": np.array([1.0, 2.0])},
    {"gate_distance": True},
    {"gate_probability": np.array([0.1, 0.2])},
    {"gate_probability": "0.9"},
    {"gate_probability": 0.0},
    {"gate_probability": 1.0},
    {"gate_probability": math.nan},
    {"gate_probability": HUGE},
    {"gate_probability": None, "gate_distance": "x"},
    {"gate_probability": 0.9, "gate_distance": 3.0},
]
BAD_Z3: list[object] = [
    [math.nan, 2.0, 0.3],
    [1.0, math.inf, 0.3],
    [HUGE, 0.0, 0.0],
    [1e308, 0.0, 0.0],  # finite, absurd
    [0.0, -2e8, 0.0],  # beyond max_distance
    [0.0, 0.0, 1e7],  # an angle beyond max_angle
    ["a", "b", "c"],
    ["1", "2", "3"],  # text is not a number, even when it parses
    [1.0, 2.0],
    np.zeros((3, 1)),
    np.array([1 + 1j, 0, 0]),
    np.array([True, False, True]),
    None,
]
BAD_R3: list[object] = [
    np.zeros((3, 3)),
    np.diag([0.01, -0.01, 0.01]),
    np.array([[0.01, 0.005, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]]),
    np.diag([math.nan, 0.01, 0.01]),
    np.eye(2),
    "R",
    [[HUGE, 0, 0], [0, 1, 0], [0, 0, 1]],
    SINGULAR_S,
]
BAD_R2: list[object] = [np.zeros((2, 2)), np.eye(3), np.diag([math.inf, 1.0]), SINGULAR_S2]


def _calls() -> list[tuple[str, str, tuple[Any, ...], dict[str, Any]]]:
    calls: list[tuple[str, str, tuple[Any, ...], dict[str, Any]]] = []
    for v in BAD_NUMBERS:
        if not isinstance(v, (bool, np.bool_)):
            # (the predicts' fast path takes what numba converts to float64, bools included:
            # checking them would cost 7 % of a predict; the checking path below refuses them)
            calls += [
                (f"predict dR={v!r}", "predict", (v, 0.1), {}),
                (f"predict dL={v!r}", "predict", (0.1, v), {}),
                (f"predict_update_pose dR={v!r}", "predict_update_pose", (v, 0.1, Z3, R3), {}),
            ]
        calls += [
            (f"predict+Q dR={v!r}", "predict", (v, 0.1), {"Q": np.eye(2) * 1e-4}),
            (f"heading theta={v!r}", "update_heading", (v, 0.01), {}),
            (f"heading variance={v!r}", "update_heading", (0.3, v), {}),
            (f"bearing={v!r}", "update_bearing", (v, 0.01, LM), {}),
            (f"bearing variance={v!r}", "update_bearing", (0.1, v, LM), {}),
        ]
    calls += [
        ("predict overflow", "predict", (1e200, 1e200), {}),
        ("predict overflow Q", "predict", (0.1, 0.1), {"Q": [[1e308, 0.0], [0.0, 1e308]]}),
        ("predict Q indefinite", "predict", (0.1, 0.1), {"Q": np.diag([1.0, -1.0])}),
        ("predict Q shape", "predict", (0.1, 0.1), {"Q": np.eye(3)}),
        ("predict Q text", "predict", (0.1, 0.1), {"Q": "Q"}),
        ("predict Q huge int", "predict", (0.1, 0.1), {"Q": [[HUGE, 0], [0, 1]]}),
        ("predict_update_pose overflow", "predict_update_pose", (1e200, 1e200, Z3, R3), {}),
    ]
    for z in BAD_Z3:
        calls += [
            (f"pose z={z!r}", "update_pose", (z, R3), {}),
            (f"predict_update_pose z={z!r}", "predict_update_pose", (0.1, 0.1, z, R3), {}),
        ]
    for R in BAD_R3:
        calls += [
            (f"pose R={R!r}", "update_pose", (Z3, R), {}),
            (f"predict_update_pose R={R!r}", "predict_update_pose", (0.1, 0.1, Z3, R), {}),
        ]
    for R in BAD_R2:
        calls += [
            (f"position R={R!r}", "update_position", ([1.0, 2.0], R), {}),
            (f"landmark R={R!r}", "update_landmark", ([5.0, 0.0], R, LM), {}),
        ]
    for g in BAD_GATES:
        calls += [
            (f"pose {g}", "update_pose", (Z3, R3), g),
            (f"predict_update_pose {g}", "predict_update_pose", (0.1, 0.1, Z3, R3), g),
            (f"heading {g}", "update_heading", (0.3, 0.01), g),
            (f"position {g}", "update_position", ([1.0, 2.0], R2), g),
            (f"landmark {g}", "update_landmark", ([5.0, 0.0], R2, LM), g),
            (f"bearing {g}", "update_bearing", (0.0, 0.01, LM), g),
        ]
    calls += [
        ("heading 1e308", "update_heading", (1e308, 0.01), {}),
        ("position nan", "update_position", ([math.nan, 0.0], R2), {}),
        ("position 1e308", "update_position", ([1e308, 0.0], R2), {}),
        ("position shape", "update_position", ([1.0, 2.0, 3.0], R2), {}),
        ("position huge int", "update_position", ([HUGE, 0], R2), {}),
        ("landmark negative range", "update_landmark", ([-1.0, 0.0], R2, LM), {}),
        ("landmark range 1e308", "update_landmark", ([1e308, 0.0], R2, LM), {}),
        ("landmark bearing 1e308", "update_landmark", ([5.0, 1e308], R2, LM), {}),
        ("landmark nan bearing", "update_landmark", ([5.0, math.nan], R2, LM), {}),
        ("landmark at nan", "update_landmark", ([5.0, 0.0], R2, [math.nan, 2.0]), {}),
        ("landmark at 1e308", "update_landmark", ([5.0, 0.0], R2, [1e308, 2.0]), {}),
        ("landmark on the robot", "update_landmark", ([5.0, 0.0], R2, "ROBOT_XY"), {}),
        ("landmark shape", "update_landmark", ([5.0, 0.0], R2, [6.0]), {}),
        ("landmark text", "update_landmark", (["5", "0"], R2, LM), {}),
        ("bearing landmark 1e308", "update_bearing", (0.1, 0.01, [6.0, 1e308]), {}),
        ("bearing on the robot", "update_bearing", (0.1, 0.01, "ROBOT_XY"), {}),
        ("reset x nan", "reset", ("X_NAN", "P_OK"), {}),
        ("reset x huge", "reset", ("X_HUGE", "P_OK"), {}),
        ("reset x shape", "reset", ([0.0, 0.0], "P_OK"), {}),
        ("reset P indefinite", "reset", ("X_OK", "P_BAD"), {}),
        ("reset P shape", "reset", ("X_OK", np.eye(2)), {}),
    ]
    return calls


CALLS = _calls()


def _make(cls: type[Filter]) -> Filter:
    return cls(wheelbase=0.5, x0=[1.0, 2.0, 0.0], P0=np.diag([0.01, 0.02, 0.003]))


def _resolve(e: Filter, args: tuple[Any, ...]) -> tuple[Any, ...]:
    n = e.x.shape[0]
    table: dict[str, object] = {
        "X_OK": np.zeros(n),
        "X_NAN": np.full(n, math.nan),
        "X_HUGE": [HUGE] + [0] * (n - 1),
        "P_OK": np.eye(n),
        "P_BAD": -np.eye(n),
        "ROBOT_XY": e.pose[:2],
    }
    return tuple(table[a] if isinstance(a, str) and a in table else a for a in args)


@pytest.mark.kernel
@pytest.mark.parametrize("cls", FILTERS, ids=lambda c: c.__name__)
def test_every_failing_call_raises_an_mssr_error_and_leaves_the_state(cls: type[Filter]) -> None:
    e = _make(cls)
    e.predict(0.05, 0.04)  # a state that is not the default one
    x0, P0, pose0 = e.x, e.P, e.pose
    failures = []
    for label, method, args, kwargs in CALLS:
        call: Callable[..., object] = getattr(e, method)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore" if numba.config.DISABLE_JIT else "error")
            try:
                call(*_resolve(e, args), **kwargs)
            except MssrError as exc:
                if not isinstance(exc, ValueError):
                    failures.append(f"{label}: {type(exc).__name__} is not a ValueError")
            except Exception as exc:  # the point: nothing else may escape
                failures.append(f"{label}: {type(exc).__name__}: {exc}")
            else:
                failures.append(f"{label}: accepted")
        if not (np.array_equal(e.x, x0) and np.array_equal(e.P, P0)):
            failures.append(f"{label}: changed the state")
            e.reset(x0, P0)
    assert not failures, "\n".join(failures)
    np.testing.assert_array_equal(e.pose, pose0)
    e.predict(0.05, 0.04)  # and the filter still works
    assert e.update_pose(Z3, R3).accepted


@pytest.mark.kernel
@pytest.mark.parametrize("cls", FILTERS, ids=lambda c: c.__name__)
def test_predict_update_pose_with_a_singular_S_undoes_the_predict(cls: type[Filter]) -> None:
    e = _make(cls)
    x0, P0 = e.x, e.P
    with pytest.raises(ConfigurationError, match="singular"):
        e.predict_update_pose(0.1, 0.12, Z3, SINGULAR_S)
    np.testing.assert_array_equal(e.x, x0)
    np.testing.assert_array_equal(e.P, P0)
    with pytest.raises(ConfigurationError, match="overflow"):
        e.predict_update_pose(1e200, 1e200, Z3, R3)
    np.testing.assert_array_equal(e.x, x0)
    np.testing.assert_array_equal(e.P, P0)


@pytest.mark.kernel
@pytest.mark.parametrize("cls", FILTERS, ids=lambda c: c.__name__)
def test_bad_numbers_are_configuration_errors_naming_the_value(cls: type[Filter]) -> None:
    e = _make(cls)
    with pytest.raises(ConfigurationError, match=r"gate_distance.*'1'"):
        e.update_heading(0.1, 0.01, gate_distance="1")  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match=r"gate_probability.*0\.1, 0\.2"):
        e.update_heading(0.1, 0.01, gate_probability=np.array([0.1, 0.2]))  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match=r"d_right.*1000000"):
        e.predict(HUGE, 0)
    with pytest.raises(ConfigurationError, match=r"z.*1000000"):
        e.update_pose([HUGE, 0, 0], R3)
    with pytest.raises(ConfigurationError, match="d_right must be a finite number, got True"):
        e.predict(True, 0.1, Q=np.eye(2) * 1e-4)
    with pytest.raises(ConfigurationError, match=r"1e\+308.*beyond the filter's bounds"):
        e.update_pose([1e308, 0.0, 0.0], R3)
    with pytest.raises(ConfigurationError, match="max_distance"):
        e.update_landmark([5.0, 0.0], R2, [1e9, 0.0])


@pytest.mark.kernel
@pytest.mark.parametrize("cls", FILTERS, ids=lambda c: c.__name__)
def test_numpy_scalars_are_ordinary_numbers(cls: type[Filter]) -> None:
    a, b = _make(cls), _make(cls)
    a.predict(np.float32(0.25), np.int64(0))
    b.predict(float(np.float32(0.25)), 0.0)
    a.predict(np.int8(1), np.uint16(1), Q=np.eye(2, dtype=np.float32) / 1024)
    b.predict(1.0, 1.0, Q=np.eye(2) / 1024)
    ra = a.update_heading(np.float32(0.5), np.float16(0.25), gate_distance=np.float32(10.0))
    rb = b.update_heading(float(np.float32(0.5)), 0.25, gate_distance=10.0)
    assert (ra.accepted, ra.nis) == (rb.accepted, rb.nis)
    a.update_landmark(np.array([5, 0], dtype=np.int32), R2.astype(np.float32), LM.astype(np.int64),
                      gate_probability=np.float64(0.999))  # fmt: skip
    b.update_landmark([5.0, 0.0], R2.astype(np.float32).astype(float), [6.0, 2.0],
                      gate_probability=0.999)  # fmt: skip
    a.update_bearing(np.float64(0.1), np.float32(0.01), (np.int64(6), np.float32(2.0)))
    b.update_bearing(0.1, float(np.float32(0.01)), (6.0, 2.0))
    a.predict_update_pose(np.float32(0.5), np.int64(0), Z3.astype(np.float32), R3)
    b.predict_update_pose(0.5, 0.0, Z3.astype(np.float32).astype(float), R3)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.P, b.P)
    c = cls(wheelbase=np.float32(0.5), delta=np.int64(0), max_distance=np.int64(1000))
    assert (c.wheelbase, c.delta, c.max_distance) == (0.5, 0.0, 1000.0)


@pytest.mark.kernel
@pytest.mark.parametrize("cls", FILTERS, ids=lambda c: c.__name__)
def test_measurement_bounds_default_and_set(cls: type[Filter]) -> None:
    e = cls(P0=np.eye(3))
    assert (e.max_distance, e.max_angle) == (DEFAULT_MAX_DISTANCE, DEFAULT_MAX_ANGLE) == (1e8, 1e6)
    # inside the bounds: accepted, however far
    assert e.update_position([9e7, -9e7], np.eye(2) * 1e12).accepted
    assert cls(P0=np.eye(3)).update_heading(-9e5, 0.01).accepted
    # the bounds are the constructor's
    small = cls(P0=np.eye(3), max_distance=100.0, max_angle=10.0)
    x0, P0 = small.x, small.P
    for call in (
        lambda: small.update_position([101.0, 0.0], R2),
        lambda: small.update_pose([0.0, -100.5, 0.0], R3),
        lambda: small.update_pose([0.0, 0.0, 10.5], R3),
        lambda: small.update_heading(-10.5, 0.01),
        lambda: small.update_landmark([100.5, 0.0], R2, [50.0, 0.0]),
        lambda: small.update_landmark([5.0, 0.0], R2, [0.0, 100.5]),
        lambda: small.update_bearing(11.0, 0.01, [5.0, 0.0]),
        lambda: small.predict_update_pose(0.1, 0.1, [0.0, 0.0, 11.0], R3),
    ):
        with pytest.raises(ConfigurationError, match=r"max_distance=100\.0 m, max_angle=10\.0 rad"):
            call()
        np.testing.assert_array_equal(small.x, x0)
        np.testing.assert_array_equal(small.P, P0)
    assert small.update_position([99.0, 0.0], R2).nis > 0.0
    # the largest float keeps only the finiteness check
    wide = cls(P0=np.eye(3), max_distance=sys.float_info.max, max_angle=sys.float_info.max)
    assert wide.update_position([1e300, 0.0], np.eye(2)).nis > 0.0
    with pytest.raises(ConfigurationError, match="not finite"):
        wide.update_position([math.inf, 0.0], np.eye(2))
    for bad in (0.0, -1.0, math.inf, math.nan, "1e8", True):
        with pytest.raises(ConfigurationError, match="max_distance"):
            cls(max_distance=bad)  # type: ignore[arg-type]
        with pytest.raises(ConfigurationError, match="max_angle"):
            cls(max_angle=bad)  # type: ignore[arg-type]
