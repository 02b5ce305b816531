"""The live view (gcs/live/liveview.py): every column, a table on a tty and one line per change otherwise, the
formation summary."""
import numpy as np

from bridge_harness import SCENARIO1
from gcs import scenario
from gcs.live.liveview import Row, cells


def test_liveview_row_has_every_column():
    assert cells(Row(3, "arducopter", "GUIDED", True, "formation", "leader", "1;2", 5.04, 812.3, 0.12, 650.4, 311.0)) == (
        "3", "arducopter", "GUIDED", "yes", "formation", "leader", "1;2", "5.0", "812", "0.1", "650/311")
    assert cells(Row(3, "px4", "?", False, "wait", "", "", 0.0, 1.0, 0.1))[-1] == "-"    # nothing counted yet


def test_liveview_redraws_a_table_on_a_tty_and_prints_one_line_per_change_otherwise():
    import io
    from gcs.live.liveview import Formation, LiveView
    row = Row(1, "px4", "OFFBOARD", True, "formation", "follower", "2;3", 5.0, 100.0, 0.1)
    summary = Formation(19.5, 20.4, 20.0, 7.25, 312.0)
    tty = io.StringIO()
    view = LiveView(tty, tty=True, redraw_every_s=0.0)
    view.update([row], "title", summary=summary)
    view.note("vehicle 1: PreArm: Need Position Estimate")
    view.update([row], "title", summary=summary)
    view.close()
    text = tty.getvalue()
    assert "\x1b[" in text and "PreArm" in text and "OFFBOARD" in text
    assert "d_min 19.5 m" in text and "d_mean 20.4 m (d̄ 20)" in text and "clearance 7.2 m" in text
    plain = io.StringIO()
    view = LiveView(plain, tty=False, redraw_every_s=0.0)
    for r in (row, row, row._replace(speed_m_s=7.0), row._replace(mode="HOLD", phase="hold")):
        view.update([r], "title", summary=summary)
    lines = plain.getvalue().splitlines()
    assert "\x1b" not in plain.getvalue()
    assert sum("vehicle 1: formation follower | px4 OFFBOARD | armed" in x for x in lines) == 1, lines
    assert sum("vehicle 1: hold" in x for x in lines) == 1 and sum("to target 312 m" in x for x in lines) == 1, lines


def test_the_formation_summary_of_positions_links_obstacles_and_target():
    from gcs.live.liveview import formation
    s = scenario.load(SCENARIO1)
    o = s.obstacles[0]
    p = np.array([[o.center_m[0] + o.radius_m + 5.0, o.center_m[1]], [o.center_m[0] + o.radius_m + 25.0, o.center_m[1]],
                  [np.nan, np.nan]])
    f = formation(p, [[1, -1], [0, 2], [-1, -1]], s, p[:2].mean(axis=0) + [0.0, 30.0])
    assert f.d_min_m == 20.0 and f.d_mean_m == 20.0 and f.to_target_m == 30.0
    assert f.clearance_m <= 5.0 + 1e-9
