# The thesis' dynamic test (seed 001, section 5.3, Figures 5.20-5.25): walking the line drawn at x = 5.0 m in
# the lab, once with normal, once with short and once with long strides, to see the stride-driven oscillation of
# the x estimate. Three walkers (ids 1-3) one after another; each stands 1 s, walks the line and leaves.
# `occpos evaluate --truth` draws the Figure 5.21-style x-error and speed plot for each straight walk.
# Units: metres, seconds, degrees, pixels. Schema: occpos.simulate.scene.
name: thesis_walk
fps: 10.0                 # Hz
duration: 30.0            # s
seed: 0
cameras:
  - file: ../calib/thesis_irl_cam.yaml
people:
  - id: 1                 # normal strides
    height: 1.867         # m (thesis Table 4.2 average)
    start: [5.0, 1.5]     # m
    heading: 90           # deg, facing +y along the line
    leave: true           # disappears at the end of the path
    path:
      - {pause: 1.0}                                   # s
      - {to: [5.0, 9.5], speed: 1.2, stride: 1.4}      # m/s, m (one gait cycle)
  - id: 2                 # short strides
    height: 1.867
    start: [5.0, 1.5]
    heading: 90
    appear: 9.0           # s, enters after walker 1 left
    leave: true
    path:
      - {pause: 1.0}
      - {to: [5.0, 9.5], speed: 0.8, stride: 0.8}
  - id: 3                 # long strides
    height: 1.867
    start: [5.0, 1.5]
    heading: 90
    appear: 21.0
    leave: true
    path:
      - {pause: 1.0}
      - {to: [5.0, 9.5], speed: 1.5, stride: 1.8}
detector:
  pixel_sigma: 0.015      # keypoint noise std / person pixel height (hip; other types: COCO OKS sigmas)
  miss_keypoint: 0.02
  miss_person: 0.01
