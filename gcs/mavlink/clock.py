"""Vehicle time on the ground: the wall clock times ``time_scale`` (1 for real aircraft; the simulator's
``--speedup`` when it runs faster than real time). Every timeout and rate of the bridge is in vehicle time."""
import asyncio


class Clock:
    def __init__(self, time_scale: float = 1.0, loop=None):
        if not time_scale > 0:
            raise ValueError(f"time scale must be > 0, got {time_scale}")
        self.scale = float(time_scale)
        self._loop = loop

    @property
    def loop(self):
        return self._loop or asyncio.get_running_loop()

    def now(self) -> float:
        """Vehicle seconds (arbitrary epoch)."""
        return self.loop.time() * self.scale

    def wall(self, vehicle_s: float) -> float:
        return vehicle_s / self.scale

    async def sleep(self, vehicle_s: float) -> None:
        await asyncio.sleep(max(0.0, vehicle_s) / self.scale)

    async def sleep_until(self, vehicle_t: float) -> None:
        await self.sleep(vehicle_t - self.now())
