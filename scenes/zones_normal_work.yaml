# Safety zones (issue 14), the false-protective scene: one hour of normal work OUTSIDE the protective field of
# the press of scenes/zones_press.yaml (same camera, same zone section). Nobody comes within S = 1.12 m of the
# press: a worker stands at a bench 2.0 m west of it (in the warning band, legs hidden by the 0.9 m bench) and
# fetches parts from a shelf; a second one walks a round past the press at 1.8 m (warning band), with a stop at
# two corners behind pallet stacks. The truth zone is never protective after the start-up interlock, so every
# tracked protective / fault second is a false protective (occpos evaluate --zones: false trips per hour).
# The paths repeat one work cycle (one line each). occpos is a monitoring and assistance layer, not a
# safety-rated device (no PL/SIL). Units: metres, seconds, degrees. Schema: occpos.simulate.scene.
name: zones_normal_work
fps: 10.0                 # Hz
duration: 3600.0          # s: one simulated hour
seed: 0                   # development seed; evaluation seed: 1 (docs/zones.md)
floor_area: [2.0, 0.0, 11.0, 10.0]   # m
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
  zones:
    - name: press
      polygon: [[7.0, 4.0], [8.0, 4.0], [8.0, 5.5], [7.0, 5.5]]
      warning_margin: 1.0
people:
  - id: 1                 # bench worker: 75 s at the bench (d = 2.0 m), 20 s at the shelf, 35 cycles
    sex: female
    start: [5.0, 4.6]
    heading: 180
    speed: 1.0
    path:
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
      - {pause: 75.0, turn: 20}
      - {to: [3.2, 8.2]}
      - {pause: 20.0}
      - {to: [5.0, 4.6]}
  - id: 2                 # walker: a round past the press at 1.8 m (east side x = 9.8, north side y = 7.3)
    sex: male
    start: [9.8, 1.0]
    heading: 90
    speed: 1.2
    path:
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
      - {to: [9.8, 7.3]}
      - {to: [3.5, 7.3]}
      - {pause: 50.0}
      - {to: [3.5, 1.0]}
      - {to: [9.8, 1.0]}
      - {pause: 50.0}
occluders:                # boxes: min/max corners [x, y, z] m
  - {name: bench, box: {min: [4.2, 3.9, 0.0], max: [4.7, 5.3, 0.9]}}          # hides the bench worker's legs
  - {name: pallets_nw, box: {min: [2.6, 6.6, 0.0], max: [3.1, 7.9, 1.1]}}     # at the walker's corners
  - {name: pallets_sw, box: {min: [2.6, 0.4, 0.0], max: [3.1, 1.6, 1.1]}}
  - {name: crates_press, box: {min: [6.0, 4.0, 0.0], max: [6.6, 5.6, 1.2]}}   # as in zones_press
