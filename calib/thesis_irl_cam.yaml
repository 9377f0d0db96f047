# The thesis lab camera (seed 001, Appendix A). Intrinsics: eq. A.1 (K, px) and A.2 (k1, k2; p1 = p2 = k3 = 0).
# Extrinsics: the world -> camera matrix A.3 from solvePnP on the landmarks of Table 4.1 (X_cam = R X + t);
# rvec = Rodrigues(R) after orthonormalising R by SVD (A.3 is orthonormal to 1e-8). The camera centre
# C = -R^T t = (-0.573, 4.773, 5.339) m: 5.34 m above the floor, looking along +x (~46 deg down) over the
# landmarks, which project to u 267..1553 px, v 329..627 px. Image size 1920 x 1080 px (cx, cy of A.1; the
# thesis gives no size explicitly: assumed full HD).
format: occpos-camera/1
name: irl
image_size: [1920, 1080]
K: [[1317.07992, 0.0, 989.3528], [0.0, 1324.36, 581.9859], [0.0, 0.0, 1.0]]
dist: [-0.3495, 0.1053, 0.0, 0.0, 0.0]
rvec: [1.770223281210153, -1.7363891715587363, 0.6675282260782089]
tvec: [4.98542743, 3.30740039, 3.9774644]
calibration:
  source: "thesis seed 001, Appendix A (eqs. A.1-A.3)"
