"""The paper's guidance (Sec. 3–5, Eq. 1–15): pure numpy, arrays in, arrays out; one module per part.

``guidance.step`` (from ``swarm``) is one guidance step for the whole swarm.
"""
from .swarm import Obstacles, Params, Setpoints, fixed_topology, neighbours_used, step, velocity  # noqa: F401
