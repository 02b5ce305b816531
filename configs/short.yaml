name: short
description: "Scenario 1's vehicles and parameters on a short course: one obstacle between the start and a target 300 m away, formation altitude 10 m. A whole mission, launch included, in about 40 s of flight (the launch tests, tests/test_bridge_launch.py)."
start: {center_m: [150.0, 150.0], spacing_m: 40.0, min_separation_m: 20.0, heading_spread_deg: 30.0}
target: {position_m: [360.0, 360.0]}
obstacles:                  # 120 m from the start centre, 175 m from the target: clear of planes waiting for
  - {center_m: [235.0, 238.0], radius_m: 20.0}   # the swarm, and of their LOITER circles after arrival
parameters:                 # as configs/scenario1.yaml
  speed_ref_m_s: 5.0
  speed_min_m_s: 2.0
  speed_max_m_s: 12.0
  turn_rate_max_deg_s: 60.0
  d_safety_m: 10.0
  d_desired_m: 50.0
  dt_s: 0.1
  k_tfa: 1.0
  k_target: 1.0
  k_psi_1_s: 2.0
  k_v_1_s: 1.0
  vehicle_radius_m: 15.0
  topology_two_neighbours: true
  avoid_distance_m: 30.0
  obstacles_all_around: true
  obstacle_slowdown: true
  vehicles_closing_only: true
  obstacle_pairs: true
  safety_filter: true       # last stage: never within d_safety, into an obstacle or out of the fence
arrival:
  radius_m: 50.0
  time_limit_s: 300.0
origin: {lat_deg: -35.363261, lon_deg: 149.165230, alt_m: 584.0}
altitude_m: 10.0
