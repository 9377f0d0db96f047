# Multi-camera scene on the real WILDTRACK camera geometry (EPFL CVLab; values from
# ../shared/data/wildtrack-calibration/wildtrack_calibration_values.json, the "intrinsic_zero" set: zero
# distortion, 1920x1080 px; tvec converted from cm to m; world z up, ground Z = 0). Five of the seven cameras
# (1.7-3.4 m high, low and oblique, as in a real hall) look at a 10 m x 14 m floor where ten people cross,
# some passing behind a kiosk and a low wall. Per-camera frame drops and timestamp jitter exercise time sync in fusion.
# Units: metres, seconds, degrees, pixels. Schema: occpos.simulate.scene.
name: wildtrack_multicam
fps: 10.0                 # Hz (WILDTRACK annotations are at 2 Hz of 60 Hz video; 10 Hz here)
duration: 40.0            # s
seed: 0
floor_area: [-1.0, 0.0, 9.0, 14.0]   # m, where false positives appear
cameras:                  # inline: image_size px, K px, dist, rvec rad (world -> camera), tvec m
  - name: CVLab1
    image_size: [1920, 1080]
    K: [[1743.4479, 0.0, 934.5202], [0.0, 1735.1566, 444.3988], [0.0, 0.0, 1.0]]
    dist: [0.0, 0.0, 0.0, 0.0, 0.0]
    rvec: [1.759099007, 0.467101008, -0.331699014]
    tvec: [-5.258942, 0.454076, 9.867235]   # m (cm / 100)
  - name: CVLab3
    image_size: [1920, 1080]
    K: [[1738.7145, 0.0, 906.5669], [0.0, 1752.8877, 462.0346], [0.0, 0.0, 1.0]]
    dist: [0.0, 0.0, 0.0, 0.0, 0.0]
    rvec: [0.551178992, 2.229501963, -1.772186995]
    tvec: [0.550716, -2.132445, 19.928457]   # m (cm / 100)
  - name: CVLab4
    image_size: [1920, 1080]
    K: [[1725.2772, 0.0, 995.0142], [0.0, 1720.5818, 520.4190], [0.0, 0.0, 1.0]]
    dist: [0.0, 0.0, 0.0, 0.0, 0.0]
    rvec: [1.664721012, 0.966862023, -0.693794012]
    tvec: [0.423619, -0.453607, 11.068573]   # m (cm / 100)
  - name: IDIAP2
    image_size: [1920, 1080]
    K: [[1742.9778, 0.0, 1001.0739], [0.0, 1746.0140, 362.4326], [0.0, 0.0, 1.0]]
    dist: [0.0, 0.0, 0.0, 0.0, 0.0]
    rvec: [1.690737963, -0.396836013, 0.355197012]
    tvec: [-3.385533, 0.628766, 10.440945]   # m (cm / 100)
  - name: IDIAP3
    image_size: [1920, 1080]
    K: [[1732.4674, 0.0, 931.2559], [0.0, 1757.5820, 459.4339], [0.0, 0.0, 1.0]]
    dist: [0.0, 0.0, 0.0, 0.0, 0.0]
    rvec: [1.643939018, 1.126188040, -0.727313995]
    tvec: [-6.489457, -0.572252, 10.527676]   # m (cm / 100)
people:                   # m, m/s, s; leave: gone at the end of the path
  - {id: 1, height: 1.62, speed: 1.1, appear: 0.0, start: [0, 1], leave: true,
     path: [{to: [8, 13]}, {pause: 2.0}, {to: [0, 1]}]}
  - {id: 2, height: 1.7, speed: 1.3, appear: 1.0, start: [8, 1], leave: true,
     path: [{to: [0, 13]}, {pause: 2.0}, {to: [8, 1]}]}
  - {id: 3, height: 1.75, speed: 1.0, appear: 3.0, start: [0, 7], leave: true,
     path: [{to: [8, 7]}, {pause: 2.0}, {to: [0, 7]}]}
  - {id: 4, height: 1.8, speed: 1.2, appear: 5.0, start: [8, 4], leave: true,
     path: [{to: [0, 10]}, {pause: 2.0}, {to: [8, 4]}]}
  - {id: 5, height: 1.86, speed: 1.4, appear: 7.0, start: [4, 0.5], leave: true,
     path: [{to: [4, 13.5]}, {pause: 2.0}, {to: [4, 0.5]}]}
  - {id: 6, height: 1.92, speed: 0.9, appear: 9.0, start: [1, 13], leave: true,
     path: [{to: [7, 1]}, {pause: 2.0}, {to: [1, 13]}]}
  - {id: 7, height: 1.68, speed: 1.25, appear: 12.0, start: [7.5, 12], leave: true,
     path: [{to: [0.5, 3]}, {pause: 2.0}, {to: [7.5, 12]}]}
  - {id: 8, height: 1.78, speed: 1.15, appear: 15.0, start: [2, 0.5], leave: true,
     path: [{to: [6, 13.5]}, {pause: 2.0}, {to: [2, 0.5]}]}
  - {id: 9, height: 1.84, speed: 1.05, appear: 18.0, start: [6, 0.5], leave: true,
     path: [{to: [2, 13.5]}, {pause: 2.0}, {to: [6, 0.5]}]}
  - {id: 10, height: 1.73, speed: 1.35, appear: 20.0, start: [0, 11], leave: true,
     path: [{to: [8, 11]}, {pause: 2.0}, {to: [0, 11]}]}
occluders:
  - name: kiosk           # box min/max corners [x, y, z] (m); placed off every walking route
    box: {min: [5.8, 7.6, 0.0], max: [7.0, 8.6, 2.2]}
  - name: low_wall        # vertical plane between floor points a, b (m), z from 0 to 1.0 m; no route crosses it
    plane: {a: [7.6, 8.0], b: [7.6, 10.5], z: [0.0, 1.0]}
detector:
  pixel_sigma: 0.015      # keypoint noise std / person pixel height (hip; other types: COCO OKS sigmas)
  miss_keypoint: 0.03     # probability a visible keypoint is not reported
  miss_person: 0.02       # probability a person is missed in a camera frame
  false_positives: 0.02   # ghost people per camera frame (Poisson mean)
  invented_ankle: 0.2     # probability per frame that an occluded ankle is reported at the occluder edge
  frame_drop: 0.01        # probability a camera frame is missing
  time_jitter: 0.005      # s, timestamp noise std per camera frame
