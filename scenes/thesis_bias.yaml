# The thesis' bias protocol (seed 001, section 4.7, eq. 4.7): a person turns 360 deg on each landmark so the
# per-keypoint floor-point biases are averaged over all orientations and several places. The simulation writes
# visits.csv (the standing/turning periods) and landmarks.csv for `occpos body fit`.
# Units: metres, seconds, degrees, pixels. Schema: occpos.simulate.scene.
name: thesis_bias
fps: 10.0                 # Hz
duration: 101.0           # s
seed: 0
cameras:
  - file: ../calib/thesis_irl_cam.yaml
landmarks:                # thesis Table 4.1 (m); the thesis used 21, 22, 23, 31, 32, 41 (Fig. 4.16)
  - {id: "21", x: 4.712, y: 1.999}
  - {id: "22", x: 4.693, y: 5.299}
  - {id: "23", x: 4.280, y: 9.204}
  - {id: "31", x: 5.252, y: 2.000}
  - {id: "32", x: 5.275, y: 5.288}
  - {id: "41", x: 6.999, y: 1.999}
people:
  - id: 1
    height: 1.867         # m
    proportion_sigma: 0.01
    speed: 1.0            # m/s between landmarks
    path:                 # visit: walk there, then stand `pause` s turning `turn` deg (counter-clockwise)
      - {visit: "21", pause: 15.0, turn: 360}
      - {visit: "31", pause: 15.0, turn: 360}
      - {visit: "41", pause: 15.0, turn: 360}
      - {visit: "32", pause: 15.0, turn: 360}
      - {visit: "22", pause: 15.0, turn: 360}
      - {visit: "23", pause: 15.0, turn: 360}
detector:
  pixel_sigma: 0.015
  miss_keypoint: 0.02
  miss_person: 0.01
