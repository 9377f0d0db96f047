"""Synthetic scenes with ground truth: people, occluders and a detector model -> keypoints JSONL per camera.

``run_scene(scene, seed)`` -> :class:`SimResult`; ``write_result(result, outdir)`` writes the files of
``occpos simulate`` (see :mod:`occpos.simulate.scene` for the scene schema).
"""

from occpos.simulate.run import SimResult, run_scene, write_result
from occpos.simulate.scene import Scene, load_scene, parse_scene

__all__ = ["SimResult", "Scene", "load_scene", "parse_scene", "run_scene", "write_result"]
