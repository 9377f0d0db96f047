# occpos camera file (occpos-camera/1). Units: pixels for image_size/K, metres for tvec.
# rvec/tvec map world -> camera (X_cam = R X_world + t); world z up, floor at z = 0.
format: "occpos-camera/1"
name: "pets2009_view001"
image_size: [768, 576]
K: [[1185.0013005117698, 0.0, 324.22149053], [0.0, 1194.6060867526883, 282.56650051], [0.0, 0.0, 1.0]]
dist: [-0.1575793863825949, 0.0719851049074768, 0.0, 0.0, -0.03153014995757256]
rvec: [1.6704897501046323, -0.9152660530342791, 0.6154749799534692]
tvec: [0.82873214225, -3.1754796051, 35.469298547]
calibration:
  extrinsics:
    source: PETS 2009 S2.L1 View_001.xml (Tsai model; OpenTraj commit 97ec1d5e), converted by scripts/convert_pets_calibration.py
    method: K = [f sx/dpx, f/dpy, Cx, Cy]; R = Rz Ry Rx (Tsai cal_tran.c); tvec = T/1000; OpenCV radial k1..k3 least-squares
      fit to kappa1 over a 97x73 grid (image + 15% margin)
    tsai:
      focal: 5.5549183034
      kappa1: 0.0051113043639
      cx: 324.22149053
      cy: 282.56650051
      sx: 1.0937855397
      dpx: 0.0051273271277
      dpy: 0.00465
      tx: 828.73214225
      ty: -3175.4796051
      tz: 35469.298547
      rx: 2.0405458695
      ry: -0.89337703748
      rz: -0.43056124791
    distortion_fit_max_px: 0.0006
    distortion_fit_grid_max_px: 0.00829
    footpoints_n: 4650
    footpoints_n_inside_image: 4620
    footpoints_max_mm: 0.086
    footpoints_mean_mm: 0.039
    footpoints_inside_max_mm: 0.086
    footpoints_max_px: 0.00549
    footpoints_mean_px: 0.0013
    tsai_transcription_max_mm: 0.07
    tsai_transcription_max_px: 0.00565
    camera_height_m: 7.0657
    date: '2026-12-12'
