"""Accuracy evaluation: landmark tables (thesis protocol) and trajectory metrics (CLEAR-MOD/MOT, IDF1)."""
