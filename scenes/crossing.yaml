# Several people crossing in the thesis lab (camera of Appendix A): five walkers on crossing diagonals and
# lines, one standing worker, a 1.4 m high shelf panel that hides legs of people walking behind it, occasional
# false positives and invented ankles. For trajectory metrics (MODA, MODP, MOTA, IDF1, ID switches).
# Units: metres, seconds, degrees, pixels. Schema: occpos.simulate.scene.
name: crossing
fps: 10.0                 # Hz
duration: 30.0            # s
seed: 0
floor_area: [3.5, 1.0, 8.5, 10.0]   # m, where false positives appear
cameras:
  - file: ../calib/thesis_irl_cam.yaml
people:
  - {id: 1, height: 1.80, start: [4.0, 1.5], heading: 45, path: [{to: [8.0, 9.5], speed: 1.2}], leave: true}
  - {id: 2, height: 1.70, start: [8.0, 1.5], heading: 135, path: [{to: [4.0, 9.5], speed: 1.0}], leave: true}
  - {id: 3, height: 1.92, start: [6.0, 10.0], heading: -90, appear: 2.0,
     path: [{to: [6.0, 1.5], speed: 1.3}, {pause: 2.0}, {to: [6.0, 6.0], speed: 1.3}], leave: true}
  - {id: 4, height: 1.65, start: [3.8, 5.0], heading: 0, appear: 4.0,
     path: [{to: [8.2, 5.0], speed: 0.9}, {pause: 3.0}, {to: [3.8, 5.5], speed: 1.1}], leave: true}
  - {id: 5, height: 1.75, start: [7.5, 8.0], heading: 180, appear: 6.0,
     path: [{to: [4.5, 3.0], speed: 1.4, stride: 1.6}], leave: true}
  - id: 6                 # a worker standing at a machine, turning now and then
    height: 1.78
    start: [7.5, 3.0]
    heading: 180
    path: [{pause: 10.0}, {turn: 90, duration: 2.0}, {pause: 8.0}, {turn: -90, duration: 2.0}, {pause: 8.0}]
occluders:
  - name: shelf           # vertical panel from a to b (floor points, m), z from 0 to 1.4 m (no route crosses it)
    plane: {a: [5.2, 8.0], b: [5.2, 9.8], z: [0.0, 1.4]}
  - name: machine         # box min/max corners [x, y, z] in m, in front of the standing worker
    box: {min: [6.6, 2.6, 0.0], max: [7.0, 3.4, 1.1]}
detector:
  pixel_sigma: 0.015      # keypoint noise std / person pixel height (hip; other types: COCO OKS sigmas)
  miss_keypoint: 0.03
  miss_person: 0.02
  false_positives: 0.02   # ghost people per frame (Poisson mean)
  invented_ankle: 0.2     # probability per frame that an occluded ankle is reported at the occluder edge
