import itertools

import numpy as np
import pytest
import yaml

from conftest import CONFIGS, SCENARIOS
from gcs import cli, scenario
from gcs.config import ConfigError


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_bundled_scenarios_load_with_table1_parameters(path):
    s = scenario.load(path)
    p = s.parameters
    assert (p.speed_ref_m_s, p.speed_min_m_s, p.speed_max_m_s) == (5.0, 2.0, 12.0)
    assert (p.turn_rate_max_deg_s, p.d_safety_m, p.d_desired_m) == (60.0, 10.0, 50.0)
    assert s.obstacles, "every paper scenario has obstacles"
    for o in s.obstacles:  # the paper's 1 x 1 km box (the moving target of scenario 4 starts outside it)
        assert -100 <= o.center_m[0] <= 1100 and -100 <= o.center_m[1] <= 1100


def test_scenario4_target_moves_as_the_paper_says():
    s = scenario.load(SCENARIOS[3])
    assert s.target.position_m == (0.0, 1500.0)
    assert s.target.speed_m_s == 5.0 and s.target.heading_enu_deg == -30.0
    np.testing.assert_allclose(s.target.position_at(10.0), [50 * np.cos(np.pi / 6), 1500 - 25.0])


def _bad(tmp_path, mutate):
    data = yaml.safe_load(SCENARIOS[0].read_text())
    mutate(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["obstacles"][2].update(radius_m=-5), "obstacles[2].radius_m: must be > 0"),
    (lambda d: d["obstacles"][0].update(radius=3), "obstacles[0].radius: unknown key"),
    (lambda d: d["parameters"].update(d_safety_m="ten"), "parameters.d_safety_m: must be a number"),
    (lambda d: d.pop("target"), "target: missing"),
    (lambda d: d["target"].update(position_m=[1.0]), "target.position_m: must have 2 items"),
    (lambda d: d["target"].update(position_m=list(d["obstacles"][1]["center_m"])), "target.position_m: inside obstacles[1]"),
    (lambda d: d["parameters"].update(speed_min_m_s=20.0), "parameters.speed_ref_m_s: must lie within"),
    (lambda d: d.update(colour="red"), "colour: unknown key"),
    (lambda d: d["parameters"].update(dt_s=float("nan")), "parameters.dt_s: must be finite"),
    (lambda d: d["start"].update(positions_m=[[0, 0], [100, 0]]), "start.positions_m: 2 positions for 7 vehicles"),
    (lambda d: d["start"].update(positions_m=[[0, 0], [50, 0], [100, 0], [150, 0], [200, 0], [55, 5], [300, 0]]),
     "start.positions_m[5]: within d_safety_m (10.0) of start.positions_m[1]"),
])
def test_bad_scenario_exits_2_naming_the_key_path(tmp_path, capsys, mutate, message):
    code = cli.main(["simulate", "--config", str(_bad(tmp_path, mutate)), "--vehicles", "7",
                     "--out", str(tmp_path / "run")])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_malformed_yaml_exits_2_with_line(tmp_path, capsys):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nobstacles: [\n")
    assert cli.main(["simulate", "--config", str(path), "--out", str(tmp_path / "run")]) == 2
    assert "not valid YAML (line" in capsys.readouterr().err


def test_missing_file_exits_2(tmp_path, capsys):
    assert cli.main(["simulate", "--config", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "r")]) == 2
    assert "nope.yaml" in capsys.readouterr().err


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_start_is_seeded_separated_and_clear_of_obstacles(path):
    s = scenario.load(path)
    for n in (3, 20):
        a, b = scenario.start_state(s, n, 4), scenario.start_state(s, n, 4)
        np.testing.assert_array_equal(a.position_m, b.position_m)
        np.testing.assert_array_equal(a.heading_rad, b.heading_rad)
        assert not np.array_equal(a.position_m, scenario.start_state(s, n, 5).position_m)
        pairs = [np.linalg.norm(a.position_m[i] - a.position_m[j]) for i, j in itertools.combinations(range(n), 2)]
        assert min(pairs) > s.parameters.d_safety_m
        for o in s.obstacles:
            assert np.all(np.linalg.norm(a.position_m - o.center_m, axis=1) > o.radius_m)


def test_explicit_topology_is_checked(tmp_path):
    path = _bad(tmp_path, lambda d: d.update(topology={2: [2]}))
    with pytest.raises(ConfigError, match=r"topology\[2\]: ids must be >= 1 and not the follower"):
        scenario.load(path)


def test_resolved_scenario_round_trips():
    s = scenario.load(SCENARIOS[1])
    assert scenario.from_dict(yaml.safe_load(yaml.safe_dump(scenario.to_dict(s)))) == s


def test_geofence_scenario_loads_with_the_default_margin_and_round_trips():
    s = scenario.load(CONFIGS / "geofence.yaml")
    p = s.parameters
    assert s.geofence.margin_m is None
    assert s.fence.margin_m == pytest.approx(2 * p.speed_max_m_s / p.turn_rate_max_rad_s)   # 22.9 m
    assert scenario.from_dict(yaml.safe_load(yaml.safe_dump(scenario.to_dict(s)))) == s
    assert "geofence" not in scenario.to_dict(scenario.load(SCENARIOS[0]))   # run files as before fences
