name: scenario2
description: "Four large obstacles: a first big one splits the swarm, a narrow channel between two nearby large circles, a last one splits it again before the target (Sec. 6.2)."
start: {center_m: [150.0, 150.0], spacing_m: 40.0, min_separation_m: 20.0, heading_spread_deg: 30.0}
target: {position_m: [900.0, 900.0]}
obstacles:
  - {center_m: [330.0, 330.0], radius_m: 100.0}
  - {center_m: [455.0, 655.0], radius_m: 110.0}
  - {center_m: [655.0, 455.0], radius_m: 110.0}
  - {center_m: [770.0, 770.0], radius_m: 60.0}
parameters:                 # Table 1, then the constants the paper leaves open
  speed_ref_m_s: 5.0        # cruise / reference speed V_c = V_r
  speed_min_m_s: 2.0        # V_min
  speed_max_m_s: 12.0       # V_max
  turn_rate_max_deg_s: 60.0 # ψ̇_max
  d_safety_m: 10.0          # d_safety
  d_desired_m: 50.0         # d̄
  dt_s: 0.1                 # control step Δt (Eq. 9)
  k_tfa: 1.0                # Eq. 6 formation gain (followers; no-leader)
  k_target: 1.0             # Eq. 6 target gain (leaders; no-leader)
  k_psi_1_s: 2.0            # Eq. 14 heading gain
  k_v_1_s: 1.0              # Eq. 15 speed gain
  vehicle_radius_m: 15.0    # R̄ of Eq. 11
  # Named departures from the paper as written (docs/results.md shows why each is needed):
  topology_two_neighbours: true  # fixed scheme: vehicle 2 follows two vehicles, not vehicle 1 alone
  avoid_distance_m: 30.0         # Eq. 10-12 sense at 30 m instead of d_safety (turn radius at V_max is 11.5 m)
  obstacles_all_around: true     # Eq. 10 without the half-plane T_i
  obstacle_slowdown: true        # Eq. 13: V_min while turning more than 90 deg away from a fixed obstacle
  vehicles_closing_only: true    # Eq. 11: only vehicles whose range is shrinking are threats
  obstacle_pairs: true           # Eq. 12 on touching obstacles (< 2 d_safety apart, e.g. a silent vehicle by one) at once
  safety_filter: true            # last stage: never within d_safety, into an obstacle or out of the fence (gcs/guidance/safety.py)
arrival:                    # not defined by the paper: swarm centroid within radius_m of the target
  radius_m: 50.0
  time_limit_s: 600.0
origin: {lat_deg: -35.363261, lon_deg: 149.165230, alt_m: 584.0}   # ArduPilot SITL's default site
altitude_m: 30.0            # formation altitude above home (MAVLink bridge)
