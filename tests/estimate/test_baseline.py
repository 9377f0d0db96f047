import numpy as np
from estimate_synth import synth_person

from occpos.estimate.baseline import ankles_estimate, box_bottom_estimate, person_box
from occpos.estimate.body import LOWER_BODY, BodyModel
from occpos.pose.keypoints import Person


def test_box_bottom_on_a_visible_person(thesis_camera):
    body = BodyModel.default()
    person = synth_person(thesis_camera, body, [5.0, 6.0], 1.75)
    e = box_bottom_estimate(thesis_camera, person, frame=3, time=0.3)
    assert e.method == "box" and e.frame == 3 and e.n_used == 1
    assert np.linalg.norm(e.xy - [5.0, 6.0]) < 0.1  # box bottom row = the feet; its centre column is the box
    assert np.all(np.linalg.eigvalsh(e.cov) > 0)


def test_box_from_keypoints_fails_when_legs_are_hidden(thesis_camera):
    """The failure the thesis replaced it for: without the legs the box ends at the hips."""
    body = BodyModel.default()
    person = synth_person(thesis_camera, body, [5.0, 6.0], 1.75, hidden=tuple(LOWER_BODY))
    person.bbox = None
    box = person_box(person)
    assert box is not None
    e = box_bottom_estimate(thesis_camera, person)
    assert np.linalg.norm(e.xy - [5.0, 6.0]) > 0.5


def test_ankles_estimate(thesis_camera):
    body = BodyModel.default()
    person = synth_person(thesis_camera, body, [4.0, 5.0], 1.75)
    e = ankles_estimate(thesis_camera, person, body, height=1.75)
    np.testing.assert_allclose(e.xy, [4.0, 5.0], atol=1e-6)
    assert e.n_used == 2 and e.method == "ankles"
    hidden = synth_person(thesis_camera, body, [4.0, 5.0], 1.75, hidden=tuple(LOWER_BODY))
    assert ankles_estimate(thesis_camera, hidden, body) is None
    assert box_bottom_estimate(thesis_camera, Person(np.zeros((17, 3)))) is None
