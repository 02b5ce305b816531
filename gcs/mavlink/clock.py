"""Vehicle time on the ground: the wall clock times ``time_scale`` (1 for real aircraft; the simulator's
``--speedup`` when it runs faster than real time). Every timeout and rate of the bridge is in vehicle time.

A simulator's speedup is a ceiling: ArduPilot SITL and vehicle_sim both run slower rather than skip time
when their machine is loaded. So with ``time_scale`` ≠ 1 the clock is paced by the vehicles (``pace``): it
never runs more than ``lead_s`` ahead of the most advanced vehicle heard recently, and a slowed simulator
does not make the bridge's timeouts fire early or its telemetry look stale. With nothing heard (a lost link)
it runs on at the full scale, so a lost link is still detected.
"""
import asyncio


class Clock:
    def __init__(self, time_scale: float = 1.0, loop=None, lead_s: float = 0.5):
        if not time_scale > 0:
            raise ValueError(f"time scale must be > 0, got {time_scale}")
        self.scale = float(time_scale)
        self._loop = loop
        self.lead_s = lead_s
        self.paced = self.scale != 1.0
        self.held_back_s = 0.0                # vehicle seconds the pacing has taken off the wall × scale
        self._base = {}                       # sysid → (ground s, its time_boot s) where we were least ahead

    @property
    def loop(self):
        return self._loop or asyncio.get_running_loop()

    def now(self) -> float:
        """Vehicle seconds (arbitrary epoch)."""
        return self.loop.time() * self.scale - self.held_back_s

    def unpaced(self) -> float:
        """Vehicle seconds as the wall clock times the scale, never held back (another epoch than ``now``): no
        vehicle's clock runs faster, a simulator's speedup being a ceiling. The plausibility gate's clock: a
        held-back ``now`` would make a vehicle's clock look ahead of ours."""
        return self.loop.time() * self.scale

    def pace(self, heard) -> None:
        """heard: (sysid, its latest time_boot s, ground time it arrived) per vehicle. Hold the clock back so
        it is at most lead_s further along than the most advanced vehicle heard within the last lead_s."""
        if not self.paced:
            return
        now, ahead = self.now(), []
        for sysid, boot_s, arrived_at in heard:
            if boot_s is None or arrived_at is None or now - arrived_at > self.lead_s:
                continue
            ground0, boot0 = self._base.setdefault(sysid, (now, boot_s))
            excess = (now - ground0) - (boot_s - boot0)
            if excess < 0 or boot_s < boot0:             # faster than so far, or rebooted
                self._base[sysid], excess = (now, boot_s), 0.0
            ahead.append(excess)
        if ahead and min(ahead) > self.lead_s:
            self.held_back_s += min(ahead) - self.lead_s

    def wall(self, vehicle_s: float) -> float:
        return vehicle_s / self.scale

    async def sleep(self, vehicle_s: float) -> None:
        await asyncio.sleep(max(0.0, vehicle_s) / self.scale)

    async def sleep_until(self, vehicle_t: float) -> None:
        await self.sleep(vehicle_t - self.now())

    async def wait(self, future, timeout_s: float) -> bool:
        """Wait for future at most timeout_s of (paced) vehicle time; whether it is done."""
        deadline = self.now() + timeout_s
        while not future.done():
            remaining = deadline - self.now()
            if remaining <= 0:
                return False
            await asyncio.wait([future], timeout=self.wall(min(remaining, 1.0)))
        return True
