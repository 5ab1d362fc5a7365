"""The robot runtime's TOML config: the paper's config round-trips, every bad value is one
line naming the table, the key and the value."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from mssr.errors import ConfigurationError
from mssr.robot.config import (
    BoardDevice,
    GpsDevice,
    LandmarkSpec,
    LmsDevice,
    Mount,
    RobotConfig,
    check_ports_exist,
    config_text,
    load_config,
    paper_config,
    paper_config_text,
    parse_config,
)

BOARD = '[devices.board]\nkind = "mssr_board"\nport = "sim"\n'


def test_printed_paper_config_parses_back_to_the_paper_config() -> None:
    text = paper_config_text()
    assert text.startswith("#")
    assert "# drive wheel diameter, m" in text  # commented, with units
    cfg = parse_config(text)
    assert cfg == paper_config()
    assert cfg.loop.period == pytest.approx(0.1)
    assert isinstance(cfg.board, BoardDevice)
    assert cfg.board.port == "/dev/ttyUSB0"
    assert isinstance(cfg.gps, GpsDevice)
    assert cfg.gps.mount == Mount(z=0.5)
    assert isinstance(cfg.lms, LmsDevice)
    assert (cfg.lms.angle_deg, cfg.lms.resolution_deg) == (
        180, 1.0)


def test_any_config_round_trips_through_its_text() -> None:
    cfg = parse_config(
        BOARD + 'right_id = 4\n[devices.gps]\nkind = "gps"\nport = "socket://h:1"\n'
        "mount = {x = 0.1, y = -0.2, z = 0.6, yaw = 0.5}\n[loop]\nrate_hz = 20\n"
        "[noise]\nadaptive_r33 = false\ngps_variance = 4.0\n"
    )
    assert cfg.loop.rate_hz == 20.0
    assert isinstance(cfg.loop.rate_hz, float)
    assert cfg.board is not None
    assert cfg.board.right_id == 4
    assert parse_config(config_text(cfg)) == cfg


def test_empty_config_is_a_robot_without_devices() -> None:
    cfg = parse_config("")
    assert cfg == RobotConfig()
    assert cfg.devices == ()
    assert cfg.board is None


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[loop]\nrate_hz = 'fast'\n", "loop.rate_hz = 'fast': must be a finite number"),
        ("[loop]\nrate = 10\n", "loop.rate = 10: unknown key"),
        ("[robot]\nwheelbase = -1\n", "robot.wheelbase = -1: must be a finite number > 0"),
        ("[robot]\nticks_per_rev = 500.5\n", "robot.ticks_per_rev = 500.5: must be an int"),
        ("[robot]\ninitial_pose = [1, 2]\n", "robot.initial_pose = [1, 2]: must be a list of 3"),
        ("[noise]\nadaptive_r33 = 1\n", "noise.adaptive_r33 = 1: must be True or False"),
        ("[xyzzy]\nx = 1\n", "unknown table 'xyzzy' (known: devices, "),
        (BOARD + "baud = '115200'\n", "devices.board.baud = '115200': must be an int"),
        (BOARD + "speed = 3\n", "devices.board.speed = 3: unknown key"),
        (BOARD + "left_id = 1\n", "devices.board.right_id/left_id/sensor_id = [1, 1, 3]"),
        (BOARD + "sensor_id = 300\n", "devices.board.sensor_id = 300: must be an int in 1..247"),
        ('[devices.board]\nkind = "mssr_board"\n', "devices.board: missing key 'port'"),
        ('[devices.board]\nkind = "mssr_board"\nport = ""\n', "devices.board.port = ''"),
        ('[devices.board]\nkind = "mssr_board"\nport = 3\n', "devices.board.port = 3"),
        ('[devices.x]\nport = "sim"\n', "devices.x: missing key 'kind'"),
        ('[devices.x]\nkind = "lidar"\nport = "sim"\n', "devices.x.kind = 'lidar': unknown kind"),
        (BOARD + '[devices.b2]\nkind = "mssr_board"\nport = "sim"\n',
         "devices.b2.kind = 'mssr_board': a second mssr_board"),
        ('[devices.g]\nkind = "gps"\nport = "sim"\nmount = {x = 1, q = 2}\n',
         "devices.g.mount.q = 2: unknown key"),
        ('[devices.g]\nkind = "gps"\nport = "sim"\nmount = 3\n', "devices.g.mount = 3: must be"),
        ('[devices.l]\nkind = "lms2xx"\nport = "sim"\nresolution_deg = 0.25\n',
         "devices.l.resolution_deg = 0.25: not a variant of a 180 deg scan"),
        ('[devices.l]\nkind = "lms2xx"\nport = "sim"\nbaud = 115200\n',
         "devices.l.baud = 115200: must be 9600, 19200, 38400 or 500000"),
        ("[limits]\nstop_distance = 1.0\n",
         "limits.stop_distance = 1.0: the sonar guard is gone: the collision monitor's "
         "[monitor] stop_margin"),
        ('[devices.g]\nkind = "gps"\nport = "sim"\ndatum = [999.0, 999.0, 0.0]\n',
         "devices.g.datum = [999.0, 999.0, 0.0]: must be [lat deg in -90..90, lon deg in"),
        ('[devices.l]\nkind = "lms2xx"\nport = "sim"\nmount = {x = 1e308}\n',
         "devices.l.mount.x = 1e+308: must be a finite number in -100.0..100.0"),
        ('[devices.g]\nkind = "gps"\nport = "sim"\nmount = {yaw = 7.0}\n',
         "devices.g.mount.yaw = 7.0: must be a finite number in"),
        (BOARD + "timeout = 1e308\n", "devices.board.timeout = 1e+308: must be a finite number"),
        ("devices = 3\n", "devices = 3: must be a table"),
        ("[loop\n", "not valid TOML"),
    ],
)
def test_bad_config_is_one_line_naming_key_and_value(text: str, expected: str) -> None:
    with pytest.raises(ConfigurationError) as info:
        parse_config(text, source="robot.toml")
    msg = str(info.value)
    assert msg.startswith("robot.toml: ")
    assert expected in msg
    assert "\n" not in msg


def test_nonexistent_device_path_is_a_config_error_urls_and_sim_are_not_checked(
    tmp_path: Path,
) -> None:
    missing = tmp_path / "ttyUSB9"
    cfg = parse_config(
        f'[devices.board]\nkind = "mssr_board"\nport = "{missing}"\n'
        '[devices.gps]\nkind = "gps"\nport = "socket://127.0.0.1:9"\n'
        '[devices.lms]\nkind = "lms2xx"\nport = "sim"\n'
    )
    with pytest.raises(ConfigurationError, match=rf"devices\.board\.port = '{missing}': no such"):
        check_ports_exist(cfg)
    check_ports_exist(cfg.without("board"))  # the URL and "sim" pass


def test_load_config_names_an_unreadable_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigurationError, match="cannot read config"):
        load_config(tmp_path / "nope.toml")
    f = tmp_path / "r.toml"
    f.write_bytes(b"\xff\xfe[loop]")
    with pytest.raises(ConfigurationError, match="not UTF-8"):
        load_config(f)
    f.write_text("[loop]\nrate_hz = 20\n")
    assert load_config(f).loop.rate_hz == 20.0


def test_all_simulated_and_without() -> None:
    cfg = paper_config().all_simulated()
    assert cfg.simulated
    assert all(d.port == "sim" for d in cfg.devices)
    less = cfg.without("gps", "lms")
    assert [d.name for d in less.devices] == ["board"]
    with pytest.raises(ConfigurationError, match="no device named 'camera'"):
        cfg.without("camera")
    assert not paper_config().simulated
    assert paper_config().noise.compass_std == pytest.approx(math.radians(0.5), abs=1e-6)


def test_the_printed_omni_block_uncommented_parses() -> None:
    text = paper_config_text()
    start = text.index("# [devices.omni]")
    block = "\n".join(line[2:] for line in text[start:].splitlines())
    cfg = parse_config(text[:start] + block)
    assert cfg.omni is not None
    assert cfg.omni.port == "/dev/video0"
    assert cfg.omni.landmarks == ()


def test_omni_landmarks() -> None:
    cfg = parse_config(
        '[devices.cam]\nkind = "omni"\nport = "sim"\n'
        'landmarks = [{label = "red", x = 1, y = 2.5, color = [0, 0, 255]}]\n'
    )
    assert cfg.omni is not None
    assert cfg.omni.landmarks == (LandmarkSpec("red", 1.0, 2.5, (0, 0, 255)),)
    assert parse_config(config_text(cfg)) == cfg
    for bad, expected in [
        ("landmarks = 3", "devices.cam.landmarks = 3: must be a list"),
        ('landmarks = [{label = "a", x = 1, y = 2}]',
         "devices.cam.landmarks[0]: missing key 'color'"),
        ('landmarks = [{label = "a", x = 1, y = 2, color = [0, 0, 256]}]',
         "devices.cam.landmarks[0].color[2] = 256"),
        ('landmarks = [{label = "a", x = 1, y = 2, color = [0, 0, 1], z = 3}]',
         "devices.cam.landmarks[0].z = 3: unknown key"),
        ('landmarks = [{label = "a", x = 1, y = 2, color = [0, 0, 1]}, '
         '{label = "a", x = 2, y = 2, color = [0, 1, 0]}]', "labels must be unique"),
        ("r_inner = 50.0\nr_outer = 40.0", "devices.cam.r_outer = 40.0: must be > r_inner"),
        ("handedness = 0", "devices.cam.handedness = 0: must be 1 or -1"),
    ]:
        with pytest.raises(ConfigurationError, match=re.escape(expected)):
            parse_config(f'[devices.cam]\nkind = "omni"\nport = "sim"\n{bad}\n')


def test_camera_sources_other_than_dev_paths_are_left_to_opencv() -> None:
    ok = parse_config('[devices.cam]\nkind = "omni"\nport = "0"\n')
    check_ports_exist(ok)  # a device index
    bad = parse_config('[devices.cam]\nkind = "omni"\nport = "/dev/mssr-no-video"\n')
    with pytest.raises(ConfigurationError, match=re.escape("cam.port = '/dev/mssr-no-video'")):
        check_ports_exist(bad)


def test_cmps03_table() -> None:
    cfg = parse_config('[devices.c]\nkind = "cmps03"\nport = "/dev/i2c-1"\naddress = 0x61\n')
    assert cfg.compass is not None
    assert cfg.compass.address == 0x61
    assert parse_config(config_text(cfg)) == cfg
    with pytest.raises(ConfigurationError, match=re.escape("devices.c.address = 128")):
        parse_config('[devices.c]\nkind = "cmps03"\nport = "sim"\naddress = 0x80\n')


def test_every_config_kind_has_one_entry_in_the_runtime_device_table() -> None:
    from mssr.robot.config import DEVICE_KINDS
    from mssr.robot.devices import DEVICES

    assert list(DEVICES)[-1] == "mssr_board"  # opened last, after every sensor's check
    assert set(DEVICES) == set(DEVICE_KINDS)
    for kind, entry in DEVICES.items():
        assert entry.kind == kind
        assert entry.config is DEVICE_KINDS[kind]
        assert (entry.role in ("fuse", "hand_on")) == bool(entry.record)
