"""The live view against clients that misbehave (issue 23 item 5, issue 24): a taken port is
one line at once with a hint, and a client that connects, subscribes and never reads cannot
hold a recording unfinished or a shutdown up."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from websockets.sync.client import ClientConnection, connect

from mssr.cli import main
from mssr.errors import DeviceError
from mssr.messages import Header, LaserScan
from mssr.record.live import SUBPROTOCOL, subscribe_request
from mssr.record.reader import RecordingFile
from mssr.record.writer import Recorder

SCAN = LaserScan(Header(1_000, "laser"), -math.pi / 2, math.pi / 2, math.pi / 360, 0.0,
                 1 / 75, 0.0, 81.91, np.linspace(0.5, 10.0, 361))


@pytest.fixture(scope="module", autouse=True)
def _foxglove_runtime() -> None:
    """foxglove-sdk keeps its network runtime (6 descriptors) from the first server of the
    process on: start it before the tests' descriptor check (as test_record_live does)."""
    Recorder(live="127.0.0.1:0").close()


@contextmanager
def _taken_port() -> Iterator[int]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield s.getsockname()[1]


def test_a_taken_port_names_it_and_hints_at_a_free_one() -> None:
    with _taken_port() as port, pytest.raises(DeviceError) as err:
        Recorder(live=f"127.0.0.1:{port}")
    assert f"127.0.0.1:{port}" in str(err.value)
    assert "'--live :0' takes a free port" in str(err.value)


def test_run_reports_a_taken_port_before_opening_devices(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with _taken_port() as port:
        assert main(["run", "--sim", "--live", str(port), "--duration", "1"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"127.0.0.1:{port}" in err
    assert "--live :0" in err


@contextmanager
def _never_reading_client(port: int, topic: str) -> Iterator[ClientConnection]:
    """Connects, subscribes to ``topic`` and from then on never reads (its library's
    one-frame queue fills, then the socket's buffers do); leaves by dropping the socket."""
    with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],  # type: ignore[list-item]
                 max_queue=1, open_timeout=30, close_timeout=1, ping_interval=None) as ws:
        try:
            channels: dict[str, int] = {}
            while topic not in channels:
                msg = json.loads(ws.recv(30))
                if msg["op"] == "advertise":
                    channels.update({c["topic"]: c["id"] for c in msg["channels"]})
            ws.send(subscribe_request({1: channels[topic]}))
            yield ws
        finally:
            ws.close_socket()


def test_a_client_that_never_reads_cannot_hold_the_recording(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    rec = Recorder(path, live="127.0.0.1:0")
    rec.scan(SCAN)
    assert rec.live_port is not None
    try:
        with _never_reading_client(rec.live_port, "/scan"):
            for _ in range(20_000):  # ~60 MB for the client: more than any socket buffers
                rec.scan(SCAN)       # (the writes never wait for it either)
            rec.close()  # bounded: the file first, then <= LIVE_STOP_TIMEOUT for the view
            info = RecordingFile(path).info()  # while the client still has not read a byte
            assert info.complete
            assert info.topic("/scan").count == 20_001  # type: ignore[union-attr]
    finally:
        rec.close()
        if rec.live_stopper is not None:
            rec.live_stopper.join(10)


def test_mssr_run_exits_while_a_client_never_reads(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mssr", "run", "--sim", "--live", ":0", "--record", str(out),
         "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("live view: ws://127.0.0.1:"), line
        port = int(line.split()[2].rsplit(":", 1)[1])
        with _never_reading_client(port, "/scan"):
            proc.send_signal(signal.SIGTERM)
            # was: no exit until the client left (> 90 s), the MCAP unfinished meanwhile
            rest, err = proc.communicate(timeout=60)
            assert proc.returncode == 0, err
            assert "recorded to" in rest
            assert RecordingFile(out).info().complete
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_the_port_is_free_once_close_returns() -> None:
    """foxglove-sdk's stop returns before its runtime closed the listening socket (about 1
    in 15 times, for a few ms): close waits for it, so a new live view can take the port at
    once (and no descriptor is left for the leak check)."""
    for _ in range(15):
        rec = Recorder(live="127.0.0.1:0")
        port = rec.live_port
        rec.close()
        with socket.socket() as s:
            s.bind(("127.0.0.1", port))  # EADDRINUSE while the old listener lives
