"""Per-person floor position from keypoints: body model, height filter, estimators, elevation."""
