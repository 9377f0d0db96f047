# occpos camera file (occpos-camera/1). Units: pixels for image_size/K, metres for tvec.
# rvec/tvec map world -> camera (X_cam = R X_world + t); world z up, floor at z = 0.
format: "occpos-camera/1"
name: "opencv_left"
image_size: [640, 480]
K: [[533.2634605161463, 0.0, 342.1245453997096], [0.0, 533.2634605161463, 233.98527576513857], [0.0, 0.0, 1.0]]
dist: [-0.2806549538161855, 0.02749485371075027, 0.0011355439509622945, -8.018222034761438e-05, 0.15426742718131958]
calibration:
  intrinsics:
    rms_px: 0.1813
    n_views: 13
    board: 9x6 inner corners
    square_m: 0.025
    flags:
    - CALIB_FIX_ASPECT_RATIO
    std:
      fx: 0.4033
      fy: 0.4033
      cx: 0.429
      cy: 0.4658
      k1: 0.005
      k2: 0.0384
      p1: 0.0001
      p2: 0.0001
      k3: 0.082
    per_image_error_px:
      left01.jpg: 0.1931
      left02.jpg: 0.1648
      left03.jpg: 0.1754
      left04.jpg: 0.1925
      left05.jpg: 0.1514
      left06.jpg: 0.1563
      left07.jpg: 0.1707
      left08.jpg: 0.2366
      left09.jpg: 0.2037
      left11.jpg: 0.1458
      left12.jpg: 0.1868
      left13.jpg: 0.1984
      left14.jpg: 0.1594
    dropped: {}
    coverage:
      cells: 0.708
      border: 0.542
      grid:
      - 8
      - 6
      hull: 0.463
    source:
    - ../shared/data/opencv-chessboard
    date: '2026-12-12T20:11:01Z'
    opencv: 5.1.0
