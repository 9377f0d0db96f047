# Safety zones (issue 14): a press (hazard polygon 1.0 x 1.5 m) seen by the thesis lab camera (5.34 m up at
# (-0.57, 4.77) m, looking +x, ~46 deg down). Two people approach the press, enter it, stand and leave, twice;
# a 1.2 m stack of crates between the camera and the press hides their ankles and knees (only the upper body is
# seen) while they stand at or in the press, another stack hides the legs on the way in. A third person passes by
# in the warning band (1.12-2.12 m from the press) without entering the protective field.
#
# Zone section (occpos-zones/1, written as zones.yaml next to truth.csv): ISO 13855 S = K (T_r + T_s) + C =
# 1.6 m/s * (0.2 + 0.5) s + 0 = 1.12 m, warning to 2.12 m. Evaluate:
#   occpos simulate scenes/zones_press.yaml -o SIM --seed N
#   occpos track -k SIM/irl.jsonl -c SIM/irl.yaml -o TRK -q
#   occpos evaluate TRK/positions.csv --truth SIM/truth.csv --zones SIM/zones.yaml -o EVAL
# occpos is a monitoring and assistance layer, not a safety-rated device (no PL/SIL).
# Units: metres, seconds, degrees. Schema: occpos.simulate.scene.
name: zones_press
fps: 10.0                 # Hz
duration: 60.0            # s
seed: 0                   # development seed; evaluation seeds: 1, 2, 3 (docs/zones.md)
floor_area: [2.0, 0.0, 11.0, 10.0]   # m
cameras:
  - file: ../calib/thesis_irl_cam.yaml
zones:
  format: occpos-zones/1
  approach_speed: 1.6     # K, m/s (ISO 13855 walking)
  stop_time: 0.5          # s, the press's stopping time
  response_time: 0.2      # s
  intrusion: 0.0          # C, m
  confidence: 0.95        # Z = 1.645 sigma_d
  restart_delay: 2.0      # s
  max_age: 0.5            # s
  zones:
    - name: press
      polygon: [[7.0, 4.0], [8.0, 4.0], [8.0, 5.5], [7.0, 5.5]]
      warning_margin: 1.0
people:
  - id: 1
    sex: male
    start: [3.0, 1.0]
    heading: 0
    speed: 1.2
    path:
      - {to: [5.0, 2.0]}
      - {to: [7.5, 4.6]}          # into the press
      - {pause: 3.0}
      - {to: [4.5, 8.5]}          # out, well beyond the warning band
      - {pause: 4.0}
      - {to: [7.4, 5.1]}          # in again
      - {pause: 2.0}
      - {to: [3.0, 9.0]}
      - {pause: 8.0}
  - id: 2
    sex: female
    appear: 12.0
    start: [10.5, 9.5]
    heading: -90
    speed: 1.1
    path:
      - {to: [9.5, 7.0]}
      - {to: [7.6, 4.9]}          # into the press from behind
      - {pause: 4.0}
      - {to: [10.5, 1.0]}
      - {pause: 3.0}
      - {to: [8.5, 4.8]}          # to its back edge: d = 0.5 m, inside the protective field
      - {pause: 2.0}
      - {to: [10.5, 9.5]}
  - id: 3
    sex: male
    appear: 5.0
    start: [3.0, 7.6]
    heading: 0
    speed: 1.0
    path:                         # 2.1 m north of the press (d = 2.1 m: warning, not protective), and back
      - {to: [9.5, 7.6]}
      - {pause: 3.0}
      - {to: [3.0, 7.6]}
      - {pause: 3.0}
      - {to: [9.5, 7.6]}
occluders:                        # boxes: min/max corners [x, y, z] m
  - {name: crates_press, box: {min: [6.0, 4.0, 0.0], max: [6.6, 5.6, 1.2]}}   # camera side of the press
  - {name: crates_aisle, box: {min: [5.2, 2.2, 0.0], max: [5.8, 3.2, 1.0]}}   # on the way in
