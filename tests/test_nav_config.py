"""The config's footprint, simulated-world, navigation and collision-monitor keys."""

from __future__ import annotations

from pathlib import Path

import pytest

from mssr.errors import ConfigurationError
from mssr.robot.config import (
    MSSR_FOOTPRINT,
    config_text,
    load_config,
    paper_config,
    parse_config,
)


def test_defaults_round_trip_and_the_body_is_the_mssr() -> None:
    from mssr.control.monitor import MSSR_FOOTPRINT as BODY
    from mssr.control.monitor import MonitorParams
    from mssr.robot.navigation import monitor_params

    cfg = paper_config()
    assert cfg.robot.footprint == MSSR_FOOTPRINT == BODY
    assert monitor_params(cfg) == MonitorParams()  # the config's defaults are the library's
    assert (cfg.sim.world, cfg.sim.obstacles, cfg.navigation.map) == ("", 0, "")
    assert cfg.monitor.stop_margin < cfg.monitor.slowdown_margin
    text = (
        "[robot]\nfootprint = [[0.4, 0.3], [-0.3, 0.3], [-0.3, -0.3], [0.4, -0.3]]\n"
        "[sim]\nobstacles = 7\n[navigation]\nresolution = 0.1\nsize = [12.0, 8.0]\n"
        "[monitor]\ntime_before_collision = 2.0\nsonar = false\n"
    )
    cfg = parse_config(text)
    assert cfg.robot.footprint[0] == (0.4, 0.3)
    assert cfg.sim.obstacles == 7
    assert cfg.navigation.size == (12.0, 8.0)
    assert cfg.monitor.sonar is False
    assert parse_config(config_text(cfg)) == cfg


def test_map_paths_are_taken_from_the_config_files_directory(tmp_path: Path) -> None:
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "lab.yaml").write_text("image: lab.pgm\n")
    conf = tmp_path / "robot.toml"
    conf.write_text('[sim]\nworld = "maps/lab.yaml"\n[navigation]\nmap = "maps/lab.yaml"\n')
    cfg = load_config(conf)
    assert cfg.sim.world == str(tmp_path / "maps" / "lab.yaml")
    assert cfg.navigation.map == cfg.sim.world
    conf.write_text('[sim]\nworld = "maps/none.yaml"\n')
    with pytest.raises(ConfigurationError, match=r"robot.toml: sim.world = 'maps/none.yaml': "
                                                 "no such file"):
        load_config(conf)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[robot]\nfootprint = [[0, 0], [1, 1]]\n", "robot.footprint = .*a polygon"),
        ("[robot]\nfootprint = [[0, 0], [1, 0], [2, 0]]\n", "robot.footprint = .*encloses no area"),
        ("[robot]\nfootprint = [[0, 0], [2, 0], [0, 1], [2, 1], [1, -1]]\n",
         "robot.footprint = .*edges 0 and 3 cross"),
        ("[robot]\nfootprint = [[0, 0], [1, 0], [0, 'a']]\n", r"robot.footprint\[2\]\[1\]"),
        ("[sim]\nobstacles = -1\n", "sim.obstacles = -1"),
        ("[sim]\nworld = 3\n", "sim.world = 3: must be a file path"),
        ("[navigation]\nresolution = 0\n", "navigation.resolution = 0"),
        ("[navigation]\nsize = [1000.0, 1000.0]\nresolution = 0.01\n", "navigation.size"),
        ("[navigation]\nmap_period = 2.0\n", "navigation.map_period = 2.0"),
        ("[monitor]\nstop_margin = 0.5\nslowdown_margin = 0.2\n", "monitor.slowdown_margin"),
        ("[monitor]\nmin_height = 2.0\n", "monitor.max_height"),
        ("[monitor]\nradius = 1\n", "monitor.radius = 1: unknown key"),
    ],
)
def test_bad_values_name_the_file_and_key(text: str, expected: str) -> None:
    with pytest.raises(ConfigurationError, match="cfg.toml: " + expected):
        parse_config(text, source="cfg.toml")
