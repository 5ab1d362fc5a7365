"""Device health: ok / stale / failed from explicit times; a supervised sensor that fails is
closed, reopened with back-off and read again."""

from __future__ import annotations

import queue
import threading

import pytest

from mssr.errors import DeviceError, MssrTimeoutError
from mssr.robot.health import FAILED, OK, STALE, HealthTracker, Reopener, SupervisedSensor
from mssr.sensor import SensorStats
from mssr.timing import poll_until


def test_tracker_states_and_rate() -> None:
    h = HealthTracker("gps", "gps", stale_after=2.0)
    h.opened(10.0)
    s = h.snapshot(10.5)
    assert s.state == STALE
    assert s.messages == 0
    assert s.age_s is None
    for t in (11.0, 12.0, 13.0):
        h.message(t)
    s = h.snapshot(13.5)
    assert s.state == OK
    assert s.messages == 3
    assert s.age_s == pytest.approx(0.5)
    assert s.rate_hz == pytest.approx(3 / 3.5)
    assert h.snapshot(15.5).state == STALE  # 2.5 s without a fix
    h.error(DeviceError("port vanished"), failed=True)
    s = h.snapshot(15.6)
    assert s.state == FAILED
    assert s.errors == 1
    assert s.last_error == "DeviceError: port vanished"
    h.opened(20.0)
    s = h.snapshot(20.1)
    assert s.state == STALE
    assert s.reopens == 1
    h.message(20.2)
    assert h.snapshot(20.3).state == OK
    assert h.snapshot(20.3).to_dict()["state"] == "ok"


class FakeSensor:
    """A driver whose measurements and failures the test feeds through a queue."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.items: queue.Queue[object] = queue.Queue()
        self.closed = threading.Event()
        self._messages = 0

    def read(self, timeout: float | None = None) -> object:
        try:
            item = self.items.get(timeout=timeout)
        except queue.Empty:
            raise MssrTimeoutError("nothing") from None
        if isinstance(item, BaseException):
            raise item
        self._messages += 1
        return item

    def close(self) -> None:
        self.closed.set()

    @property
    def stats(self) -> SensorStats:
        return SensorStats(messages=self._messages)


def test_supervised_sensor_reopens_after_a_failure_and_reads_again() -> None:
    first = FakeSensor("first")
    second = FakeSensor("second")
    opens: queue.Queue[FakeSensor | BaseException] = queue.Queue()
    opens.put(DeviceError("no answer"))  # the first reopen attempt fails
    opens.put(second)

    def opener() -> FakeSensor:
        item = opens.get(timeout=5.0)
        if isinstance(item, BaseException):
            raise item
        return item

    h = HealthTracker("lms", "lms2xx", stale_after=1.0)
    sup = SupervisedSensor(first, opener, h, read_timeout=0.05, backoff=(0.01, 0.02))
    try:
        first.items.put("scan 1")
        assert poll_until(sup.take, 5.0, 0.005) == "scan 1"
        assert sup.take() is None  # taken once
        first.items.put(DeviceError("cable pulled"))
        assert first.closed.wait(5.0)
        second.items.put("scan 2")
        assert poll_until(sup.take, 5.0, 0.005) == "scan 2"
        final = h.snapshot(0.0)
        assert final.messages == 2
        assert final.errors == 2  # the pulled cable and the failed reopen
        assert final.last_error is not None
    finally:
        sup.close()
    assert second.closed.is_set()


def test_supervised_sensor_fails_a_silent_device() -> None:
    silent = FakeSensor("silent")
    h = HealthTracker("gps", "gps", stale_after=0.05)
    gate = threading.Event()

    def opener() -> FakeSensor:
        gate.wait(5.0)
        raise DeviceError("still gone")

    sup = SupervisedSensor(silent, opener, h, read_timeout=0.02, fail_after=0.1,
                           backoff=(0.01, 0.01))
    try:
        assert silent.closed.wait(5.0)  # closed for its silence
        assert poll_until(lambda: True if h.failed else None, 5.0, 0.005)
        assert "no data for" in (h.snapshot(0.0).last_error or "")
    finally:
        gate.set()
        sup.close()


def test_reopener_hands_over_the_new_device_once() -> None:
    h = HealthTracker("board", "mssr_board", stale_after=0.5)
    h.opened(0.0)
    tries = iter([DeviceError("silent"), "board 2"])

    def opener() -> str:
        item = next(tries)
        if isinstance(item, BaseException):
            raise item
        return item

    r: Reopener[str] = Reopener(opener, h, backoff=(0.01, 0.01))
    try:
        assert r.ready() is None
        r.start()
        assert poll_until(r.ready, 5.0, 0.005) == "board 2"
        assert r.ready() is None
        assert h.snapshot(0.0).reopens == 1
        assert h.snapshot(0.0).errors == 1
    finally:
        r.close()
