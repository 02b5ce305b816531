"""Malformed scenario files, generated: every one exits 2 naming its key path, never a traceback."""
import copy

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import SCENARIOS
from gcs import cli

VALID = yaml.safe_load(SCENARIOS[0].read_text())
NUMERIC = [("parameters", k) for k, v in VALID["parameters"].items() if isinstance(v, float) and k != "avoid_distance_m"] + \
          [("arrival", "radius_m"), ("arrival", "time_limit_s"), ("start", "spacing_m"), ("altitude_m",)]
MAPPINGS = [(), ("parameters",), ("start",), ("target",), ("arrival",), ("origin",), ("obstacles", 0)]
REQUIRED = [("name",), ("start",), ("target",), ("start", "center_m"), ("target", "position_m"),
            ("obstacles", 1, "center_m"), ("obstacles", 2, "radius_m")]
NOT_A_NUMBER = st.one_of(st.text(max_size=5), st.booleans(), st.none(), st.lists(st.integers(), max_size=2),
                         st.dictionaries(st.text(max_size=3), st.integers(), max_size=1))


def path_text(path) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def at(doc, path):
    for part in path:
        doc = doc[part]
    return doc


def run_check(tmp_path, doc, vehicles=7):
    f = tmp_path / "fuzz.yaml"
    f.write_text(yaml.safe_dump(doc) if not isinstance(doc, str) else doc)
    return cli.main(["check", "--config", str(f), "--vehicles", str(vehicles)])


fuzz = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@fuzz
@given(where=st.sampled_from(MAPPINGS), key=st.text("abcdefghij_", min_size=1, max_size=8))
def test_unknown_key_is_named(tmp_path, capsys, where, key):
    doc = copy.deepcopy(VALID)
    mapping = at(doc, where)
    if key in mapping:
        return
    mapping[key] = 1
    assert run_check(tmp_path, doc) == 2
    assert f"{path_text(where + (key,))}: unknown key" in capsys.readouterr().err


@fuzz
@given(where=st.sampled_from(REQUIRED))
def test_missing_key_is_named(tmp_path, capsys, where):
    doc = copy.deepcopy(VALID)
    del at(doc, where[:-1])[where[-1]]
    assert run_check(tmp_path, doc) == 2
    assert f"{path_text(where)}: missing" in capsys.readouterr().err


@fuzz
@given(where=st.sampled_from(NUMERIC), value=NOT_A_NUMBER)
def test_wrong_type_is_named(tmp_path, capsys, where, value):
    doc = copy.deepcopy(VALID)
    at(doc, where[:-1])[where[-1]] = value
    assert run_check(tmp_path, doc) == 2
    assert f"{path_text(where)}: must be a number" in capsys.readouterr().err


@fuzz
@given(index=st.integers(0, len(VALID["obstacles"]) - 1), radius=st.floats(-1e6, 0.0))
def test_non_positive_radius_is_named(tmp_path, capsys, index, radius):
    doc = copy.deepcopy(VALID)
    doc["obstacles"][index]["radius_m"] = radius
    assert run_check(tmp_path, doc) == 2
    assert f"obstacles[{index}].radius_m: must be > 0" in capsys.readouterr().err


@fuzz
@given(index=st.integers(0, len(VALID["obstacles"]) - 1), dx=st.floats(-0.9, 0.9), dy=st.floats(-0.9, 0.9))
def test_target_inside_an_obstacle_is_named(tmp_path, capsys, index, dx, dy):
    doc = copy.deepcopy(VALID)
    o = doc["obstacles"][index]
    r = o["radius_m"] * 0.7
    doc["target"]["position_m"] = [o["center_m"][0] + dx * r, o["center_m"][1] + dy * r]
    assert run_check(tmp_path, doc) == 2
    assert f"target.position_m: inside obstacles[{index}]" in capsys.readouterr().err


@fuzz
@given(listed=st.integers(1, 6), extra=st.integers(1, 5))
def test_more_vehicles_than_listed_start_positions_is_named(tmp_path, capsys, listed, extra):
    doc = copy.deepcopy(VALID)
    doc["start"]["positions_m"] = [[100.0 * i, 0.0] for i in range(listed)]
    vehicles = max(listed + extra, 3)                    # the smallest mesh: fewer is refused before the file
    assert run_check(tmp_path, doc, vehicles=vehicles) == 2
    assert f"start.positions_m: {listed} positions for {vehicles} vehicles" in capsys.readouterr().err


@fuzz
@given(text=st.text(max_size=80))
def test_arbitrary_text_never_raises(tmp_path, capsys, text):
    assert run_check(tmp_path, text) in (0, 2)
    err = capsys.readouterr().err
    assert "Traceback" not in err


# --- geofence: a keep-in polygon round scenario 1's box; every malformed one exits 2 naming its key path ---
SQUARE = [[0.0, 0.0], [1000.0, 0.0], [1000.0, 1000.0], [0.0, 1000.0]]
FENCED = {**copy.deepcopy(VALID), "geofence": {"polygon_m": SQUARE, "margin_m": 20.0}}
coordinate = st.floats(-1e4, 1e4)


def fenced(polygon=None, **geofence):
    doc = copy.deepcopy(FENCED)
    if polygon is not None:
        doc["geofence"]["polygon_m"] = polygon
    doc["geofence"].update(geofence)
    return doc


def test_the_fenced_scenario_is_valid(tmp_path):
    assert run_check(tmp_path, FENCED) == 0


@st.composite
def malformed_geofence(draw):
    """(document, the message naming its key path)."""
    kind = draw(st.sampled_from(["few", "non-finite", "not-a-number", "arity", "repeat", "crossing", "margin",
                                 "target-outside", "start-outside", "positions-outside", "unknown-key"]))
    i, j = draw(st.integers(0, 3)), draw(st.integers(0, 1))
    if kind == "few":
        few = draw(st.lists(st.tuples(coordinate, coordinate).map(list), max_size=2))
        return fenced(few), f"geofence.polygon_m: must have at least 3 vertices, got {len(few)}"
    if kind in ("non-finite", "not-a-number"):
        polygon = copy.deepcopy(SQUARE)
        polygon[i][j] = draw(st.sampled_from([float("nan"), float("inf"), -float("inf")]) if kind == "non-finite"
                             else NOT_A_NUMBER)
        word = "finite" if kind == "non-finite" else "a number"
        return fenced(polygon), f"geofence.polygon_m[{i}][{j}]: must be {word}"
    if kind == "arity":
        polygon = copy.deepcopy(SQUARE)
        polygon[i] = polygon[i] + [0.0] * draw(st.integers(1, 2))
        return fenced(polygon), f"geofence.polygon_m[{i}]: must have 2 items"
    if kind == "repeat":
        polygon = copy.deepcopy(SQUARE)
        polygon.insert(i + 1, list(polygon[i]))
        return fenced(polygon), f"geofence.polygon_m[{i + 1}]: repeats geofence.polygon_m[{i}]"
    if kind == "crossing":                      # a bow-tie: two neighbouring vertices swapped
        polygon = copy.deepcopy(SQUARE)
        polygon[i], polygon[(i + 1) % 4] = polygon[(i + 1) % 4], polygon[i]
        return fenced(polygon), "geofence.polygon_m: not a simple polygon"
    if kind == "margin":
        return fenced(margin_m=draw(st.floats(-1e6, 0.0))), "geofence.margin_m: must be > 0"
    if kind in ("target-outside", "start-outside"):  # a small square round the one, away from the other
        key = "start" if kind == "target-outside" else "target"
        cx, cy = VALID[key]["center_m" if key == "start" else "position_m"]
        r = draw(st.floats(5.0, 200.0))
        box = [[cx - r, cy - r], [cx + r, cy - r], [cx + r, cy + r], [cx - r, cy + r]]
        other = "target.position_m" if kind == "target-outside" else "start.center_m"
        return fenced(box), f"{other}: outside geofence.polygon_m"
    if kind == "positions-outside":
        doc = fenced()
        doc["start"]["positions_m"] = [[100.0 + 40.0 * k, 100.0] for k in range(7)]
        doc["start"]["positions_m"][i] = [draw(st.floats(1001.0, 1e4)), 100.0]
        return doc, f"start.positions_m[{i}]: outside geofence.polygon_m"
    key = draw(st.text("abcdefghij_", min_size=1, max_size=8).filter(lambda k: k not in ("polygon_m", "margin_m")))
    return fenced(**{key: 1}), f"geofence.{key}: unknown key"


@fuzz
@given(case=malformed_geofence())
def test_malformed_geofence_is_named(tmp_path, capsys, case):
    doc, message = case
    assert run_check(tmp_path, doc) == 2
    assert message in capsys.readouterr().err
