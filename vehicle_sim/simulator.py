"""The I/O loop: one selector over every link, driving the synchronous physics step from outside."""
import json
import logging
import math
import selectors
import signal
import sys
from dataclasses import dataclass, field

import numpy as np

from gcs import scenario as scenario_mod
from gcs.mavlink import signing

from .boot import Boot
from .clock import SimClock
from .faults import Channel, Faults
from .flavours import FLAVOURS
from .inner_loops import PaperLoop
from .links import open_link
from .params import Params
from .physics import Airframe, Swarm
from .radio import BUFFER_B
from .sensors import Sensors
from .truth_log import TruthLog

log = logging.getLogger(__name__)
CLIMB = {"arducopter": (2.5, 1.5), "arduplane": (5.0, 5.0), "px4": (3.0, 1.0)}   # up, down m/s


@dataclass
class Options:
    config: str
    vehicles: int = 1
    seed: int = 0
    flavour: str = "arducopter"
    connect: str | None = None            # one link for all vehicles
    listen: str | None = None             # "udp" or "tcp": one link per vehicle
    host: str = "127.0.0.1"
    base_port: int = 5760                 # 0: free ports, printed on the READY line
    port_step: int = 10
    speedup: float = 1.0
    dt_s: float = 0.05
    boot_s: float | None = None           # until arming is accepted, the boot scaled to it; None: the firmware's
    wind_m_s: tuple = (0.0, 0.0)
    gps_noise_m: float = 0.0
    faults: Faults = field(default_factory=Faults)
    log_path: str | None = None
    params: dict = field(default_factory=dict)
    dynamics: str = "paper"               # "paper": Eq. 14-15; "firmware": each autopilot's inner loop
    duration_s: float = math.inf          # simulated seconds, then exit
    signing_key: bytes | None = None      # MAVLink 2 signing, as an ArduPilot keyed by SETUP_SIGNING
    radio_bps: float | None = None        # a SiK-like radio on every link at this air rate (bit/s)
    radio_buffer_b: int = BUFFER_B        # each side's transmit buffer
    radio_ecc: bool = False               # golay error correction (every byte twice)


def _edge(active: bool, window, t_s: float):
    """A fault's window (start, end) at t_s: True when it opens, False when it closes, None otherwise."""
    if window is None:
        return None
    start, end = window
    if not active and start <= t_s < end:
        return True
    return False if active and t_s >= end else None


class Simulator:
    def __init__(self, o: Options):
        self.o = o
        sc = scenario_mod.load(o.config)
        start = scenario_mod.start_state(sc, o.vehicles, o.seed)
        cls = FLAVOURS[o.flavour]
        p = sc.parameters
        up, down = CLIMB[o.flavour]
        airframe = Airframe(p.speed_min_m_s if cls.mav_type == 1 else 0.0, p.speed_max_m_s, p.turn_rate_max_rad_s,
                            up, down, p.k_psi_1_s, p.k_v_1_s, wind_drifts=cls.mav_type == 1)
        specs = cls.make_param_specs()
        if o.dynamics == "paper":
            specs = cls.paper_param_specs(specs, p)
        loop = (PaperLoop(airframe) if o.dynamics == "paper"
                else cls.loop_class(o.vehicles, **cls.loop_settings(Params(specs))))
        self.swarm = Swarm(airframe, start.position_m, start.heading_rad, o.wind_m_s, loop)
        rngs = [np.random.default_rng([o.seed, k]) for k in range(2)]
        self.sensors = Sensors(self.swarm, sc.origin, cls.projection, o.gps_noise_m, rngs[0], start.position_m)
        self.vehicles = [cls(i, i + 1, self.swarm, self.sensors, sc.origin, Boot(cls.boot_timeline, o.boot_s,
                                  fix=i + 1 not in o.faults.no_fix), specs, o.params) for i in range(o.vehicles)]
        unknown = sorted(set(o.params) - {s.name for s in specs})
        if unknown:
            log.warning("%s has no parameter %s: ignored", o.flavour, ", ".join(unknown))
        if cls.sysid_param in o.params:
            log.warning("%s from the boot parameters ignored: vehicle k is sysid k", cls.sysid_param)
        self.links = self._open_links()
        if o.signing_key is not None:
            for v in self.vehicles:
                signing.setup(v.mav, o.signing_key, signing.radio_status_only)
            for link in self.links:
                link.signing_key = o.signing_key
        self.log_every = max(1, round(p.dt_s / o.dt_s))
        self.truth = TruthLog(o.log_path) if o.log_path else None
        self.piloted = set()                 # vehicles a pilot flies (--pilot)
        self.running = True
        self.steps = 0

    def _open_links(self):
        o = self.o
        count = iter(range(10**6))

        def channels():           # each direction of each link its own seeded stream of fault draws
            return tuple(Channel(o.faults, np.random.default_rng([o.seed, 2, next(count)])) for _ in range(2))

        if o.connect:
            link = open_link(o.connect, *channels())
            link.vehicles = list(self.vehicles)
            links = [link]
        else:
            kind = {"udp": "udpin", "tcp": "tcpin"}[o.listen]
            links = []
            for v in self.vehicles:
                port = 0 if o.base_port == 0 else o.base_port + o.port_step * v.i
                link = open_link(f"{kind}:{o.host}:{port}", *channels())
                link.vehicles = [v]
                links.append(link)
        for link in links:
            for v in link.vehicles:
                v.link = link
            if o.radio_bps is not None:
                link.fit_radio(o.radio_bps, o.radio_buffer_b, o.radio_ecc)
        return links

    def stop(self, *_):
        self.running = False

    def _apply_scheduled_faults(self, t_s):
        f = self.o.faults
        for v in self.vehicles:
            if f.from_arming and v.first_armed_s is None:
                continue
            t = t_s - v.first_armed_s if f.from_arming else t_s
            sysid = v.i + 1
            edge = _edge(v.silent, f.silent_s.get(sysid), t)
            if edge is not None:
                log.warning("vehicle %d %s at %.1f s", sysid, "falls silent" if edge else "is heard again", t_s)
                v.silent = edge
            edge = _edge(v.deaf, f.deaf_s.get(sysid), t)
            if edge is not None:
                log.warning("vehicle %d %s at %.1f s", sysid, "goes deaf" if edge else "hears again", t_s)
                v.deaf = edge
            pilot = f.pilot.get(sysid)
            edge = _edge(v in self.piloted, pilot and pilot[:2], t)
            if edge:
                v.pilot_takes_over(pilot.heading_deg, pilot.speed_m_s)
                self.piloted.add(v)
                course_deg, speed_m_s, alt_m = v.pilot_command()
                log.warning("vehicle %d is flown by its pilot at %.1f s: heading %.0f°, %.1f m/s, %.1f m",
                            sysid, t_s, course_deg, speed_m_s, alt_m)
            elif edge is False:
                self.piloted.discard(v)
                v.pilot_hands_back(t_s)
                log.warning("vehicle %d is handed back at %.1f s (%s)", sysid, t_s, v.mode_name)
            if v.frozen is None and f.freeze_at_s.get(sysid, math.inf) <= t:
                log.warning("vehicle %d telemetry freezes at %.1f s", sysid, t_s)
                v.freeze(t_s)
            edge = _edge(bool(self.sensors.glitch_m[v.i].any()), f.glitch_s.get(sysid), t)
            if edge:
                angle = np.random.default_rng([self.o.seed, 3, v.i]).uniform(0.0, 2 * math.pi)
                self.sensors.set_glitch(v.i, f.glitch_m * np.array((math.cos(angle), math.sin(angle))))
                log.warning("vehicle %d GPS glitches at %.1f s: its position jumps %.0f m", sysid, t_s, f.glitch_m)
            elif edge is False:
                self.sensors.set_glitch(v.i, (0.0, 0.0))
                log.warning("vehicle %d GPS recovers at %.1f s", sysid, t_s)

    def tick(self, t_s):
        """Step the physics up to t_s, then let every vehicle react and talk."""
        dt = self.o.dt_s
        stepped = False
        while self.swarm.t_s + dt <= t_s + 1e-9:
            for v in self.piloted:               # whatever it was told since, the pilot's command is flown
                v.fly_pilot()
            self.swarm.step(dt)
            self.steps += 1
            stepped = True
            if self.truth and self.steps % self.log_every == 0:
                self.truth.write(self.swarm)
        now = self.swarm.t_s
        for link in self.links:
            link.deliver_due(now)
        if stepped:
            self._apply_scheduled_faults(now)
            for v in self.vehicles:
                v.update(now)
        for v in self.vehicles:
            v.send_due(now)

    def run(self) -> int:
        sel = selectors.DefaultSelector()
        for link in self.links:
            link.register(sel)
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self.stop)
        ready = {"ready": True, "links": [[v.sysid for v in l.vehicles] + [list(l.address)] for l in self.links]}
        print(json.dumps(ready), flush=True)
        if self.truth:
            self.truth.write(self.swarm)
        self.clock = SimClock(self.o.speedup, max_step_s=2 * self.o.dt_s)   # starved: time slows, never jumps
        try:
            while self.running and self.swarm.t_s < self.o.duration_s:
                self.tick(self.clock.now_s())
                next_s = min([self.swarm.t_s + self.o.dt_s] + [l.next_due_s for l in self.links])
                for key, _ in sel.select(self.clock.wall_s_until(next_s)):
                    key.data(self.swarm.t_s)
        finally:
            if self.clock.lost_s > 0:
                log.warning("CPU-starved: simulated time ran %.1f s behind --speedup %g (longest gap %.2f simulated s)",
                            self.clock.lost_s, self.o.speedup, self.clock.largest_stall_s)
            for link in self.links:
                summary = link.radio_summary()
                if summary:
                    (log.warning if sum(link.radio.dropped) else log.info)("%s", summary)
                link.close()
            if self.truth:
                self.truth.close()
            sys.stdout.flush()
        return 0
