"""Multi-person tracking in floor metres (Kalman, association, life cycle), outputs and the track pipeline."""
