"""Drawing: annotated video frames and the top-down floor map (OpenCV only)."""
