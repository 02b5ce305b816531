name: fixed-wing
description: "Scenario 1's layout scaled 5x for fixed-wing aircraft (airspeed 12-20 m/s, ~13 deg/s turns): three obstacles between start and target in a 5 x 5 km box."
# Why these sizes. ArduPlane (SITL 4.7, default parameters) turns its course at 12-13 deg/s at 15 m/s and
# never flies below AIRSPEED_MIN 10 m/s (../shared/data/ardupilot-sitl): at 15 m/s with a_lat 3.3 m/s² its
# tightest turn has a 68 m radius (121 m at 20 m/s), against the paper copter's 5-12 m. Every length of
# scenario 1 is scaled 5x so that the geometry asks of the plane what scenario 1 asks of the copter: d̄ 250 m
# (about 3.5 turn diameters at cruise), d_safety 50 m, obstacles of radius 200-450 m, a 5 km box, a start disc
# of 200 m spacing, the avoidance sensing at 200 m (more than a turn diameter at cruise).
start: {center_m: [750.0, 750.0], spacing_m: 200.0, min_separation_m: 100.0, heading_spread_deg: 30.0, speed_m_s: 15.0}
target: {position_m: [4250.0, 4250.0]}
obstacles:
  - {center_m: [1650.0, 1950.0], radius_m: 300.0}
  - {center_m: [2950.0, 2700.0], radius_m: 450.0}
  - {center_m: [2350.0, 3650.0], radius_m: 200.0}
parameters:
  speed_ref_m_s: 15.0       # V_c: the trace's guided airspeed; AIRSPEED_MIN 10, AIRSPEED_MAX 30 bound the vehicle
  speed_min_m_s: 12.0       # V_min: 2 m/s above AIRSPEED_MIN, so the speed band is never clipped by the plane
  speed_max_m_s: 20.0       # V_max
  turn_rate_max_deg_s: 15.0 # ψ̇_max: the bank limit rarely binds; the acceleration below does at cruise
  lateral_accel_max_m_s2: 3.3        # a_lat: 12.6 deg/s at 15 m/s, as SITL flew its GUIDED_CHANGE_HEADING turns
  longitudinal_accel_max_m_s2: 0.5   # a_lon: TECS slows a plane by ~0.5 m/s² (0.5 g TECS_SINK_MIN / V at 20 m/s)
  d_safety_m: 50.0          # d_safety
  d_desired_m: 250.0        # d̄
  dt_s: 0.1                 # control step Δt (Eq. 9)
  k_tfa: 1.0                # Eq. 6 formation gain (followers; no-leader)
  k_target: 1.0             # Eq. 6 target gain (leaders; no-leader)
  k_psi_1_s: 1.0            # Eq. 14 heading gain (half the copter's: a plane's course lags its bank)
  k_v_1_s: 0.5              # Eq. 15 speed gain (TECS changes airspeed slowly)
  vehicle_radius_m: 30.0    # R̄ of Eq. 11
  # Named departures from the paper as written (docs/results.md shows why each is needed):
  topology_two_neighbours: true
  avoid_distance_m: 200.0        # Eq. 10-12 sense at 200 m: a turn diameter at cruise (136 m) and then some
  obstacles_all_around: true
  obstacle_slowdown: true
  vehicles_closing_only: true
  obstacle_pairs: true
  single_neighbour_midpoint: true  # Eq. 3 with one far neighbour: gather at its midpoint, not the fictitious centroid (followers orbited)
  safety_filter: true            # last stage: never within d_safety, into an obstacle or out of the fence
arrival:                    # swarm centroid within radius_m of the target
  radius_m: 250.0
  time_limit_s: 1500.0
origin: {lat_deg: -35.363261, lon_deg: 149.165230, alt_m: 584.0}   # ArduPilot SITL's default site
altitude_m: 50.0            # TKOFF_ALT: the plane's TAKEOFF mode levels off here
