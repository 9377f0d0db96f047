# The thesis' static test (seed 001, section 5.3, Table 5.5): one person stands on each surveyed landmark of
# Table 4.1 in view of the lab camera of Appendix A, no occlusion. Units: metres, seconds, degrees, pixels.
# Schema: occpos.simulate.scene (unknown keys are rejected).
name: thesis_static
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
detector:                  # occpos.simulate.detector.DetectorModel (defaults for keys not given)
  pixel_sigma: 0.015       # keypoint noise std / person pixel height, for a hip (other types: COCO OKS sigmas)
  miss_keypoint: 0.02      # probability a visible keypoint is not reported
  miss_person: 0.01        # probability the person is not detected in a frame
