# The thesis' static test with occlusion (seed 001, section 5.3, Table 5.6): as thesis_static, but a tool trolley
# (0.45 m deep, 0.6 m wide, 1.0 m high box) stands 0.55 m in front of the person, between person and camera,
# while they stand on each landmark, hiding knees and ankles (only the upper body is seen, thesis Fig. 5.10).
# Units: metres, seconds, degrees, pixels.
# Schema: occpos.simulate.scene (unknown keys are rejected).
name: thesis_occluded
fps: 10.0                 # Hz, frame rate (the thesis ran at ~10-20 FPS)
duration: 56.0            # s
seed: 0                   # default seed; `occpos simulate --seed N` overrides it
cameras:
  - file: ../calib/thesis_irl_cam.yaml   # path relative to this file
landmarks:                # thesis Table 4.1 (m)
  - {id: "21", x: 4.712, y: 1.999}
  - {id: "22", x: 4.693, y: 5.299}
  - {id: "23", x: 4.280, y: 9.204}
  - {id: "31", x: 5.252, y: 2.000}
  - {id: "32", x: 5.275, y: 5.288}
  - {id: "33", x: 5.417, y: 9.235}
  - {id: "41", x: 6.999, y: 1.999}
  - {id: "44", x: 6.996, y: 10.380}
people:
  - id: 1
    height: 1.867          # m, thesis Table 4.2 average of the six test persons (186.7 cm)
    proportion_sigma: 0.01 # std of keypoint height ratios (thesis Table 4.3 std 0.004-0.014)
    speed: 1.0             # m/s between landmarks
    stride: 1.4            # m, one gait cycle (left + right step)
    path:                  # visit: walk to the landmark, stand `pause` s there (a visits.csv row)
      - {visit: "21", pause: 5.0}
      - {visit: "31", pause: 5.0}
      - {visit: "41", pause: 5.0}
      - {visit: "32", pause: 5.0}
      - {visit: "22", pause: 5.0}
      - {visit: "23", pause: 5.0}
      - {visit: "33", pause: 5.0}
      - {visit: "44", pause: 5.0}
occluders:                 # boxes: min/max corners [x, y, z] in m; during_visit: only while landmark is visited
  - {name: trolley_21, during_visit: "21", box: {min: [4.000, 1.955, 0.0], max: [4.450, 2.555, 1.0]}}
  - {name: trolley_22, during_visit: "22", box: {min: [3.921, 4.944, 0.0], max: [4.371, 5.544, 1.0]}}
  - {name: trolley_23, during_visit: "23", box: {min: [3.649, 8.533, 0.0], max: [4.099, 9.133, 1.0]}}
  - {name: trolley_31, during_visit: "31", box: {min: [4.530, 1.936, 0.0], max: [4.980, 2.536, 1.0]}}
  - {name: trolley_32, during_visit: "32", box: {min: [4.502, 4.940, 0.0], max: [4.952, 5.540, 1.0]}}
  - {name: trolley_33, during_visit: "33", box: {min: [4.751, 8.606, 0.0], max: [5.201, 9.206, 1.0]}}
  - {name: trolley_41, during_visit: "41", box: {min: [6.258, 1.888, 0.0], max: [6.708, 2.488, 1.0]}}
  - {name: trolley_44, during_visit: "44", box: {min: [6.329, 9.753, 0.0], max: [6.779, 10.353, 1.0]}}
detector:                  # occpos.simulate.detector.DetectorModel (defaults for keys not given)
  pixel_sigma: 0.015       # keypoint noise std / person pixel height, for a hip (other types: COCO OKS sigmas)
  miss_keypoint: 0.02      # probability a visible keypoint is not reported
  miss_person: 0.01        # probability the person is not detected in a frame
  invented_ankle: 0.3      # probability per frame that a hidden ankle is reported at the trolley's edge
  invented_conf: [0.15, 0.35]  # its confidence range (thesis Table 5.2: fake ankles at 0.22 and 0.31)
