"""Ground truth as ``trajectory.csv``: ``t,id,x,y,psi,v,role,neighbors`` (role and neighbors empty)."""

HEADER = "t,id,x,y,psi,v,role,neighbors\n"


class TruthLog:
    def __init__(self, path):
        self.file = open(path, "w", buffering=1 << 16)
        self.file.write(HEADER)

    def write(self, swarm) -> None:
        t = swarm.t_s
        p, psi, v = swarm.position_m, swarm.heading_rad, swarm.speed_m_s
        self.file.write("".join(f"{t:.3f},{i + 1},{p[i, 0]:.3f},{p[i, 1]:.3f},{psi[i]:.5f},{v[i]:.3f},,\n"
                                for i in range(swarm.n)))

    def close(self) -> None:
        self.file.close()
