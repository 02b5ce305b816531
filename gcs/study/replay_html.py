"""replay.html: a flight a person can scrub through, in one self-contained file (plotly.js inlined, no network).

Top: obstacles, the keep-in fence, the target, every vehicle's track, and under a time slider the vehicles
(squares lead, circles follow) with their mesh links (the neighbours the guidance used at that step). Below:
d_min(t) and d_mean(t) (Eq. 16-19) against d̄ and d_safety, with the slider's time as a cursor. Play/pause
steps through the flight. ``#step=K`` in the address opens it at step K (as if the slider were moved there).

Flights longer than ``MAX_STEPS`` steps are thinned for the file to every k-th step (k = ⌈T / MAX_STEPS⌉,
the last step kept); d_min's curve keeps each window's smallest value, so no close approach is lost.
"""
import json
import math
from pathlib import Path

import numpy as np

from . import metrics
from ..scenario import Scenario

MAX_STEPS = 2000
PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;margin:8px}} #controls{{display:flex;gap:12px;align-items:center}}
#slider{{flex:1}} #clock{{font-variant-numeric:tabular-nums;min-width:9em}}</style></head>
<body><div id="controls"><button id="play" type="button">Play</button>
<input id="slider" type="range" min="0" max="{last}" value="0" step="1" aria-label="time">
<span id="clock"></span></div>
{plot}
<script>
const R = {data};
const gd = document.getElementById("replay"), slider = document.getElementById("slider"),
      clock = document.getElementById("clock"), play = document.getElementById("play");
const trace = uid => gd.data.findIndex(d => d.uid === uid);
function show(k) {{
  const n = R.n, lx = [], ly = [], vx = [], vy = [], sym = [];
  for (let i = 0; i < n; i++) {{
    const a = (k * n + i) * 2;
    vx.push(R.xy[a]); vy.push(R.xy[a + 1]); sym.push(R.leader[k * n + i] ? "square" : "circle");
    for (let s = 0; s < 2; s++) {{
      const j = R.nb[(k * n + i) * 2 + s];
      if (j < 0) continue;
      const b = (k * n + j) * 2;
      lx.push(R.xy[a], R.xy[b], null); ly.push(R.xy[a + 1], R.xy[b + 1], null);
    }}
  }}
  const t = R.t[k];
  Plotly.restyle(gd, {{x: [lx, vx, [t, t], [R.target[2 * k]]], y: [ly, vy, R.cursor_y, [R.target[2 * k + 1]]]}},
                 ["links", "vehicles", "cursor", "target_now"].map(trace));
  Plotly.restyle(gd, {{"marker.symbol": [sym]}}, [trace("vehicles")]);
  clock.textContent = "t = " + t.toFixed(1) + " s  (" + (k + 1) + "/" + R.t.length + ")";
  slider.value = k; gd.dataset.step = k;
}}
let timer = null;
function stop() {{ clearInterval(timer); timer = null; play.textContent = "Play"; }}
play.addEventListener("click", () => {{
  if (timer) return stop();
  if (+slider.value >= R.t.length - 1) show(0);
  play.textContent = "Pause";
  timer = setInterval(() => {{ const k = Math.min(+slider.value + R.stride, R.t.length - 1);
    show(k); if (k >= R.t.length - 1) stop(); }}, 50);
}});
slider.addEventListener("input", () => show(+slider.value));
const asked = /step=(\\d+)/.exec(location.hash);
if (asked) {{ slider.value = Math.min(+asked[1], R.t.length - 1); slider.dispatchEvent(new Event("input")); }}
else show(0);
</script></body></html>
"""


def thinned(t_len: int) -> np.ndarray:
    """The steps the file keeps: all up to MAX_STEPS, else every k-th and the last."""
    stride = max(1, math.ceil(t_len / MAX_STEPS))
    keep = np.arange(0, t_len, stride)
    return keep if keep[-1] == t_len - 1 else np.append(keep, t_len - 1)


def _colors(n: int) -> list[str]:
    import plotly.colors
    palette = plotly.colors.qualitative.Plotly if n <= 10 else plotly.colors.qualitative.Light24
    return [palette[i % len(palette)] for i in range(n)]


def figure(flight, s: Scenario, title: str, keep):
    """The plotly figure at the first kept step; the traces the slider moves have uids (links, vehicles,
    cursor, target_now)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    p = s.parameters
    pos = flight.position_m[keep]
    n = pos.shape[1]
    colors = _colors(n)
    d_min_t, _ = metrics.pair_extremes(flight.position_m)
    d_mean_t = metrics.d_mean(flight.position_m, flight.neighbors)
    bounds = np.append(keep[1:], len(flight.t_s))
    d_min_kept = np.array([np.nanmin(d_min_t[a:b]) if np.isfinite(d_min_t[a:b]).any() else np.nan
                           for a, b in zip(keep, bounds)])
    t = flight.t_s[keep]
    fig = make_subplots(rows=2, cols=1, row_heights=[0.74, 0.26], vertical_spacing=0.08)
    if s.fence is not None:
        ring = np.vstack((s.fence.polygon_m, s.fence.polygon_m[:1]))
        fig.add_trace(go.Scatter(x=ring[:, 0], y=ring[:, 1], mode="lines", name="geofence",
                                 line=dict(color="black", dash="dash", width=1)), 1, 1)
    for i in range(n):
        fig.add_trace(go.Scatter(x=pos[:, i, 0].round(2), y=pos[:, i, 1].round(2), mode="lines",
                                 name=f"vehicle {i + 1}",
                                 line=dict(color=colors[i], width=1), opacity=0.6, hoverinfo="name"), 1, 1)
    target = flight.target_m[keep]
    if not np.allclose(target, target[0]):
        fig.add_trace(go.Scatter(x=target[:, 0], y=target[:, 1], mode="lines", name="target path",
                                 line=dict(color="goldenrod", dash="dot")), 1, 1)
    fig.add_trace(go.Scatter(x=[], y=[], mode="lines", uid="links", name="mesh links",
                             line=dict(color="green", width=1.2), hoverinfo="skip"), 1, 1)
    fig.add_trace(go.Scatter(x=pos[0, :, 0], y=pos[0, :, 1], mode="markers+text", uid="vehicles", name="vehicles",
                             text=[str(i + 1) for i in range(n)], textposition="top center",
                             marker=dict(color=colors, size=10, line=dict(color="black", width=0.6))), 1, 1)
    fig.add_trace(go.Scatter(x=target[:1, 0], y=target[:1, 1], mode="markers", uid="target_now", name="target",
                             marker=dict(symbol="star", size=16, color="gold", line=dict(color="black", width=1))),
                  1, 1)
    for name, values, color in (("d_min", d_min_kept, "crimson"), ("d_mean", d_mean_t[keep], "royalblue")):
        fig.add_trace(go.Scatter(x=t, y=np.round(values, 3), mode="lines", name=name, uid=name, line=dict(color=color)),
                      2, 1)
    top = float(np.nanmax(np.concatenate((d_min_kept, d_mean_t[keep], [p.d_desired_m]))) * 1.1)
    fig.add_trace(go.Scatter(x=[t[0], t[0]], y=[0, top], mode="lines", uid="cursor", name="time",
                             line=dict(color="black", width=1.5), showlegend=False), 2, 1)
    for value, label, dash in ((p.d_desired_m, "d̄", "dash"), (p.d_safety_m, "d_safety", "dot")):
        fig.add_hline(y=value, line=dict(color="gray", dash=dash, width=1), annotation_text=label, row=2, col=1)
    for o in s.obstacles:
        (x, y), r = o.center_m, o.radius_m
        fig.add_shape(type="circle", x0=x - r, y0=y - r, x1=x + r, y1=y + r, fillcolor="rgba(214,39,40,0.5)",
                      line=dict(width=0), layer="below", row=1, col=1)
    fig.update_xaxes(title_text="x East (m)", row=1, col=1)
    fig.update_yaxes(title_text="y North (m)", scaleanchor="x", scaleratio=1, row=1, col=1)
    fig.update_xaxes(title_text="t (s)", row=2, col=1)
    fig.update_yaxes(title_text="distance (m)", range=[0, top], row=2, col=1)
    fig.update_layout(title=title, height=900, margin=dict(l=60, r=20, t=50, b=40), template="plotly_white")
    return fig, top


def missing() -> str | None:
    """Why replay.html cannot be written here (plotly is the ``html`` extra, not installed), or None."""
    try:
        import plotly  # noqa: F401
    except ImportError:
        return "replay.html not written: plotly is not installed (pip install 'gcs-swarm[html]')"
    return None


def write(path, flight, s: Scenario, title: str = "") -> None:
    """replay.html for a flight (the run contract's Flight) in scenario s."""
    keep = thinned(len(flight.t_s))
    fig, top = figure(flight, s, title or s.name, keep)
    plot = fig.to_html(full_html=False, include_plotlyjs=True, div_id="replay", config={"responsive": True})
    data = {"n": int(flight.position_m.shape[1]), "t": np.round(flight.t_s[keep], 3).tolist(),
            "xy": np.round(flight.position_m[keep], 2).ravel().tolist(),
            "nb": flight.neighbors[keep].astype(int).ravel().tolist(),
            "leader": flight.leader[keep].astype(int).ravel().tolist(),
            "target": np.round(flight.target_m[keep], 2).ravel().tolist(),
            "cursor_y": [0, top], "stride": max(1, len(keep) // 600)}
    page = PAGE.format(title=title or s.name, last=len(keep) - 1, plot=plot,
                       data=json.dumps(data, separators=(",", ":")))
    Path(path).write_text(page, encoding="utf-8")
