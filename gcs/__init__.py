"""Ground-control guidance for UAV swarms: the decentralized triangular-mesh guidance of
Bassolillo et al. (Drones 2022, 6(1), 7), an offline simulator, and a MAVLink bridge."""
