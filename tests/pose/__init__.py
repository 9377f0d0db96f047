"""Tests of occpos.pose (a package so that test_model.py does not clash with tests/camera/test_model.py)."""
