import numpy as np

from occpos.pose.boxes import box_iou


def test_hand_worked_ious():
    a = np.array([[0, 0, 10, 10], [0, 0, 2, 2]], float)
    b = np.array([[5, 0, 15, 10], [20, 20, 30, 30]], float)
    # overlap 5x10 = 50, union 100 + 100 - 50 = 150; disjoint -> 0; (0,0,2,2) vs (5,0,15,10) -> 0
    np.testing.assert_allclose(box_iou(a, b), [[50 / 150, 0.0], [0.0, 0.0]], atol=1e-9)
    np.testing.assert_allclose(np.diag(box_iou(a, a)), [1.0, 1.0], atol=1e-9)
    assert box_iou(np.zeros((0, 4)), b).shape == (0, 2)
    assert np.isnan(box_iou(np.full((1, 4), np.nan), b)).all()
