# Safety zones (issue 14), a MOVING zone: an AGV drives a lane at x = 9 m back and forth (0.8 m/s, pose by time
# in zones_agv_pose.csv), its zone (1.2 x 0.8 m body plus 0.6 m ahead, in the AGV's frame: x forward) is placed
# by that pose at each frame time. ISO/TS 15066 form: machine_speed 0.8 m/s gives S_p = S_h + S_r + S_s + C =
# 1.6 * (0.2 + 0.5) + 0.8 * 0.2 + 0.8 * 0.5 + 0 = 1.68 m (stopping distance taken as v_r * stop_time).
# Two people cross the lane and wait beside it; a 1.0 m crate row along the lane hides their legs there.
#   occpos simulate scenes/zones_agv.yaml -o SIM --seed N
#   occpos track -k SIM/irl.jsonl -c SIM/irl.yaml -o TRK -q
#   occpos evaluate TRK/positions.csv --truth SIM/truth.csv --zones SIM/zones.yaml -o EVAL
# occpos is a monitoring and assistance layer, not a safety-rated device (no PL/SIL).
# Units: metres, seconds, degrees. Schema: occpos.simulate.scene.
name: zones_agv
fps: 10.0                 # Hz
duration: 60.0            # s (the pose file covers 0-72 s)
seed: 0                   # development seed; evaluation seeds: 1, 2, 3 (docs/zones.md)
floor_area: [2.0, 0.0, 12.0, 10.0]   # m
cameras:
  - file: ../calib/thesis_irl_cam.yaml
zones:
  format: occpos-zones/1
  approach_speed: 1.6
  stop_time: 0.5
  response_time: 0.2
  intrusion: 0.0
  confidence: 0.95
  restart_delay: 2.0
  max_age: 0.5
  machine_speed: 0.8      # v_r, m/s (ISO/TS 15066)
  zones:
    - name: agv
      polygon: [[-0.6, -0.4], [1.2, -0.4], [1.2, 0.4], [-0.6, 0.4]]   # machine frame, x forward (m)
      warning_margin: 0.5
      moving: {file: zones_agv_pose.csv}
people:
  - id: 1
    sex: male
    start: [5.0, 5.0]
    heading: 0
    speed: 1.2
    path:
      - {pause: 3.0}
      - {to: [11.0, 5.0]}        # crosses the lane at about 7 s, AGV near y = 6.6
      - {pause: 5.0}
      - {to: [8.0, 2.5]}         # waits beside the lane, behind the crates
      - {pause: 12.0}
      - {to: [5.0, 8.0]}
      - {pause: 6.0}
      - {to: [11.0, 8.0]}
      - {pause: 10.0}
  - id: 2
    sex: female
    appear: 20.0
    start: [11.5, 2.0]
    heading: 180
    speed: 1.0
    path:
      - {to: [8.1, 6.0]}         # beside the lane as the AGV passes
      - {pause: 8.0}
      - {to: [5.0, 3.0]}
      - {pause: 5.0}
      - {to: [11.5, 6.5]}
occluders:
  - {name: crates_lane, box: {min: [7.3, 2.0, 0.0], max: [7.7, 7.0, 1.0]}}   # along the lane, camera side
