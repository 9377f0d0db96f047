"""The one configuration schema of occpos: every tunable parameter, its default, unit, meaning and range.

A config file is YAML with the same nesting as :class:`Config`; any key it omits keeps its default and any key
the schema does not know is an error naming the file and the dotted key. A value of the wrong type, outside its
field's range (every float must be finite), or breaking a rule between two fields (e.g. ``height.min_height <
height.max_height``) is an error naming the file, the dotted key and what was expected (:func:`check_config`).
``occpos config show`` prints the effective configuration with a comment per parameter.

Sections: ``pose`` (2D pose stage), ``estimate`` (per-person floor position), ``height`` (person height
filter), ``track`` (Kalman tracker), ``fuse`` (multi-camera), ``mqtt`` (transport), ``output``, ``web`` (live console).

To add a parameter: add a field to its section with ``p(default, unit, help, <range>)``; nothing else is needed.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from occpos.errors import InputError


@dataclass(frozen=True)
class Allowed:
    """The values a config field accepts beyond its type.

    ``ge`` / ``gt`` / ``le`` / ``lt`` bound a number, or every item of a list of numbers (floats must also be
    finite); ``lengths`` are the list lengths accepted (0 = empty), ``whole`` asks whole-number items, ``box``
    an ordered box ``[x0, y0, x1, y1]`` (x0 < x1, y0 < y1); ``choices`` are the strings accepted; ``names``
    asks a list of non-empty strings (e.g. camera ids) instead of numbers.
    """

    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    lengths: tuple[int, ...] = ()
    whole: bool = False
    box: bool = False
    choices: tuple[str, ...] = ()
    names: bool = False

    def admits(self, v: float) -> bool:
        """Whether the number ``v`` is finite and within the bounds."""
        return (math.isfinite(v) and (self.ge is None or v >= self.ge) and (self.gt is None or v > self.gt)
                and (self.le is None or v <= self.le) and (self.lt is None or v < self.lt))

    def bounds(self) -> str:
        """The bounds in words: ' >= 0', ' in [0, 1]', ' in (0, 1)' or ''."""
        lo = f"[{self.ge:g}" if self.ge is not None else f"({self.gt:g}" if self.gt is not None else ""
        hi = f"{self.le:g}]" if self.le is not None else f"{self.lt:g})" if self.lt is not None else ""
        if lo and hi:
            return f" in {lo}, {hi}"
        if lo:
            return f" {'>=' if lo[0] == '[' else '>'} {lo[1:]}"
        return f" {'<=' if hi[-1] == ']' else '<'} {hi[:-1]}" if hi else ""


def _copier(default: list | dict) -> Any:
    """A default_factory giving a fresh shallow copy of ``default`` (a mutable default is never shared)."""
    return functools.partial(copy.copy, default)


def p(default: Any, unit: str, help: str, **allowed: Any) -> Any:  # noqa: A002 - 'help' reads best here
    """A config field with its unit ('-' for none), a one-line help text and its range (:class:`Allowed`
    keywords: ``ge``, ``gt``, ``le``, ``lt``, ``lengths``, ``whole``, ``box``, ``choices``)."""
    meta = {"unit": unit, "help": help, "allowed": Allowed(**allowed)}
    if isinstance(default, (list, dict)):
        return field(default_factory=_copier(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class PoseConfig:
    model: str = p("", "path", "ONNX pose model file or bundled name ('yolo11n-pose-int8': faster, approximate); "
                   "empty = the bundled yolo11n-pose (AGPL-3.0)")
    imgsz: list[int] = p([1280, 960], "px", "network input [width, height]; multiples of the model stride",
                         gt=0, lengths=(1, 2), whole=True)
    conf: float = p(0.25, "-", "minimum person score kept", ge=0, le=1)
    iou: float = p(0.6, "-", "IoU threshold of non-maximum suppression between person boxes", ge=0, le=1)
    keypoint_conf: float = p(0.0, "-", "keypoints below this confidence are written with confidence 0", ge=0, le=1)
    roi: list[float] = p([], "px", "region of interest [x0, y0, x1, y1] in original pixels; empty = whole frame",
                         ge=0, lengths=(0, 4), box=True)
    backend: str = p("auto", "-", "inference backend: 'auto' (OpenVINO when installed, else onnxruntime), "
                     "'onnxruntime', 'openvino' (CPU plugin, LATENCY hint, intra_op_threads threads) or 'cuda' "
                     "(onnxruntime-gpu's CUDAExecutionProvider); same model file and outputs on all "
                     "(occpos.pose.backends)", choices=("auto", "onnxruntime", "openvino", "cuda"))
    intra_op_threads: int = p(2, "-", "onnxruntime intra-op threads (cores used by one inference)", ge=0)
    inter_op_threads: int = p(1, "-", "onnxruntime inter-op threads", ge=0)
    thread_spinning: bool = p(False, "-", "let onnxruntime threads spin-wait between operators: neutral on an idle "
                              "machine, 1.37-1.47x slower measured here when other processes share the cores")
    queue_size: int = p(8, "frames", "bounded frame queue between the capture thread and the pipeline", ge=1)
    live_queue_size: int = p(1, "frames", "frame queue of a live source (webcam, rtsp://, http:// stream) in occpos "
                             "track: 1 = when the job is behind only the newest frame waits (older ones are "
                             "dropped and counted), so latency stays within one frame period of the processing "
                             "time", ge=1)
    overlap: bool = p(True, "-", "occpos track from a source: pose inference in its own thread (and the annotated "
                      "video in another), overlapped with decoding and with estimation, tracking and outputs "
                      "(occpos.app.pipeline); false = one thread, stage after stage")
    rect: bool = p(True, "-", "pad the network input only to the next stride multiple (faster on frames whose "
                   "aspect ratio differs from imgsz); false = exactly imgsz")
    max_det: int = p(300, "people", "most people kept per frame (Ultralytics default)", ge=1)
    floor_area: list[float] = p([], "m", "floor area [x0, y0, x1, y1] watched; with a camera it sets the ROI to "
                                "where a person standing there can appear; empty = off", lengths=(0, 4), box=True)
    roi_max_height: float = p(2.2, "m", "tallest person assumed by the floor-area ROI", gt=0)
    roi_margin: int = p(16, "px", "margin added around the floor-area ROI", ge=0)
    adaptive: int = p(0, "frames", "track-guided adaptive pose (occpos.pose.adaptive): full ROI pass every N "
                      "frames, crops around the people already found in between; a NEW person is found up to "
                      "N-1 frames late; 0 = off (full pass every frame)", ge=0)
    adaptive_margin: float = p(16.0, "px", "adaptive crops: fixed margin per side around a known person's box", ge=0)
    adaptive_margin_frac: float = p(0.2, "-", "adaptive crops: extra margin per side, fraction of the box height "
                                    "(motion between frames)", ge=0)
    adaptive_hold: int = p(2, "frames", "adaptive crops: frames a person missed by the crops keeps its crop", ge=0)
    adaptive_coarse: list[int] = p([], "px", "adaptive: also a low-resolution pass [width, height] (e.g. [320, "
                                   "256]) over the ROI on crop frames; people it finds get a full-scale crop in the "
                                   "same frame (no delay for people large enough for it); empty = off",
                                   gt=0, lengths=(0, 1, 2), whole=True)
    adaptive_person_px: float = p(128.0, "px", "adaptive crops: a crop runs at a lower scale than the full pass "
                                  "when its smallest known person would be taller than this in the network "
                                  "input; 0 = always the full-pass scale", ge=0)
    adaptive_motion_margin: list[float] = p([8.0, 0.1], "px, -", "adaptive crops: [px, fraction of the box "
                                            "height] margin per side for a person seen in two consecutive looks, "
                                            "around the constant-velocity prediction; empty = the wide margin for "
                                            "everyone", ge=0, lengths=(0, 2))
    adaptive_mosaic: bool = p(True, "-", "adaptive crops: all crops of a frame in ONE inference (packed with 32 px "
                              "of grey between them); false = one inference per crop")
    adaptive_full_model: str = p("", "path", "adaptive: a cheaper model for the full passes (e.g. "
                                 "'yolo11n-pose-int8'); the people it finds are then looked at in crops with the "
                                 "main model (keypoints from the main model); empty = the main model")


@dataclass
class EstimateConfig:
    method: str = p("wmean", "-", "'wmean' (thesis eq. 4.8, bias-corrected weighted mean) or 'lsq' "
                    "(least squares on the weighted reprojection error)", choices=("wmean", "lsq"))
    min_keypoint_conf: float = p(0.3, "-", "keypoints below this confidence are not used for position", ge=0, le=1)
    conf_floor: float = p(0.05, "-", "confidence used in weights is max(c, conf_floor)", ge=0, le=1)
    pixel_sigma: float = p(2.0, "px", "keypoint pixel noise at 100 px person height, scales with height", ge=0)
    outlier_threshold: float = p(0.35, "m", "keypoint floor points farther than this from the robust "
                                 "consensus are rejected", gt=0)
    min_keypoints: int = p(1, "-", "fewest usable keypoints for an estimate", ge=1)
    estimate_elevation: bool = p(False, "-", "solve for the feet's height above the floor when fully visible")
    box_cue: bool = p(True, "-", "also use the detection box's bottom centre as a floor point (body model "
                      "box_bottom entry; only while the legs are seen: box_cue_tolerance)")
    box_cue_tolerance: float = p(0.05, "-", "box cue only when the lowest confident ankle row is within this x box "
                                 "height of where an upright person standing on the box bottom has it (PETS "
                                 "frames 0-399, fitted body: keeps 2141 of 2169 legs-seen boxes, 1st-99th "
                                 "percentile -0.022..+0.050, the 28 dropped 0.29 m off vs 0.15; tracked MODP "
                                 "0.723 / 0.724 / 0.725 at 0.03 / 0.05 / 0.08: the tight end kept for occlusion)", ge=0)
    body_offsets: bool = p(True, "-", "remove the body model's body-frame keypoint offsets (nose ahead of the body "
                           "axis, shoulders to the sides), turned by the heading measured from the head, shoulder "
                           "and hip floor points (occpos.estimate.heading); no effect for a body model without "
                           "offsets")
    body_default: str = p("auto", "-", "shipped body model used without --body: 'coco' (COCO-17 convention: "
                          "OpenPose, COCO results JSON), 'yolo' (the bundled YOLO11n-pose, with its box cue) or "
                          "'auto' (yolo when the bundled model runs or a keypoints JSONL names a yolo model, else "
                          "coco)", choices=("auto", "coco", "yolo"))
    heading_max_sigma: float = p(0.5, "rad", "the offsets are removed only when the measured heading's standard "
                                 "error is below this, else none are (a heading off by D leaves 2 sin(D/2) of an "
                                 "offset: RMS 0.48 x offset at 0.5 rad, worse than not removing it beyond 60 deg)",
                                 ge=0)


@dataclass
class HeightConfig:
    default: float = p(1.75, "m", "population default person height used until one is measured", gt=0)
    default_sigma: float = p(0.08, "m", "standard deviation of the default height", ge=0)
    window: int = p(15, "frames", "k: length of the sliding list of height measurements (thesis eq. 4.5)", ge=2)
    max_std: float = p(0.03, "m", "the list's mean is accepted when its standard deviation is below this", ge=0)
    min_height: float = p(1.2, "m", "measurements below this are rejected (crouching, bending)", ge=0)
    max_height: float = p(2.2, "m", "measurements above this are rejected", gt=0)
    min_sigma: float = p(0.01, "m", "floor of the accepted height's standard deviation (std / sqrt(k) below it)", ge=0)
    profile_window: int = p(10, "frames", "personal body profile: the last this many per-keypoint heights measured "
                            "while fully visible are kept per track (0 = no profile: ratio x height always); short "
                            "because they depend on the person's heading", ge=0)
    profile_max_std: float = p(0.05, "m", "a keypoint's profile height is accepted when the standard deviation of "
                               "its window (at least half full) is below this", ge=0)


@dataclass
class TrackConfig:
    process_noise: float = p(1.5, "m/s^2", "white-acceleration noise of the constant-velocity model", ge=0)
    gate_mahalanobis: float = p(3.5, "-", "association gate on the Mahalanobis distance (chi, 2 dof)", gt=0)
    gate_metres: float = p(1.0, "m", "hard gate on the Euclidean distance to the prediction", gt=0)
    image_cost_weight: float = p(0.2, "-", "weight of the image-space keypoint cost in association", ge=0)
    low_score: float = p(0.1, "-", "detections between low_score and pose.conf enter the second pass", ge=0, le=1)
    high_score: float = p(0.25, "-", "detections scoring at least this enter the first pass and may start "
                          "tracks (keep equal to pose.conf; the pose stage then runs with conf = low_score)",
                          ge=0, le=1)
    birth_hits: int = p(3, "frames", "hits needed before a track is confirmed", ge=1)
    meas_sigma_floor: float = p(0.0, "m", "added in quadrature to the frame-to-frame part of each estimate's "
                                "standard deviation in the Kalman update (errors the per-frame covariance misses; "
                                "the slow part, person height and proportions, is added to the rows instead). 0: the "
                                "estimator's covariance carries pixel noise, body scatter and height errors itself "
                                "(chosen of 0 / 0.02 / 0.03 / 0.05 / 0.10 on simulated development scenes, seed 1: "
                                "the most honest covariance; docs/protocol.md)", ge=0)
    slow_sigma_floor: float = p(0.0, "m", "added (per axis, in quadrature) to every row's covariance as an error "
                                "that no filter averages out and the estimator does not model (a pose model's own "
                                "keypoint convention, annotation habits of the truth); 0 on the simulated scenes, "
                                "whose errors the estimator models; on PETS (development data, truth ~10 cm noisy) "
                                "0.10 m gives 0.93 of the truths inside the 95 % ellipse, 0 gives 0.47 "
                                "(docs/protocol.md)", ge=0)
    gate_sigma_floor: float = p(0.10, "m", "added in quadrature to each estimate's standard deviation in the "
                                "association gate only (a person's keypoint bias drifts over seconds and gait sways "
                                "the legs: consecutive estimates of one person differ by more than white noise, "
                                "and a gate too tight starts duplicate tracks: MODA 0.90 instead of 0.95 on the "
                                "simulated 1-1.5 m cameras without it); 0.10 m: the thesis' measured real-footage "
                                "error (~8 cm) rounded up, the old meas_sigma_floor", ge=0)
    recover: bool = p(True, "-", "recovery pass: a confirmed track that both passes left unmatched takes a free "
                      "high-score detection near where it was last seen (within gate_metres; OC-SORT's "
                      "observation-centric recovery, Cao et al. 2023) and restarts its motion there, instead of "
                      "coasting while its person starts a duplicate track")
    max_coast: float = p(2.0, "s", "a lost track is predicted (coasts) this long, then deleted", ge=0)
    confirmed_first: bool = p(False, "-", "confirmed tracks take the high-score detections before tentative ones "
                              "(ByteTrack's order; measured neutral on PETS frames 0-399, see docs/multicamera.md)")
    weak_sigma: float = p(0.0, "m", "detections whose major-axis standard deviation exceeds this go to the second "
                          "(confirmed-only, no birth) pass with the low-score ones, so a track takes a precise "
                          "detection over a vague one near it; 0 = off (the fused tracker uses fuse.anchor_sigma)",
                          ge=0)
    standing_speed: float = p(0.15, "m/s", "below this speed a track is 'standing'", ge=0)
    smooth: bool = p(False, "-", "run the RTS smoother over each track after the run (offline)")


@dataclass
class FuseConfig:
    window: float = p(0.0, "s", "time window aligning cameras; 0 = half a frame period", ge=0)
    cluster_distance: float = p(5.0, "-", "cut of the complete-linkage clustering on the Mahalanobis distance "
                                "under the summed covariances (5: best MODA on the bench scene, measured)", gt=0)
    max_distance: float = p(3.0, "m", "estimates farther apart than this are never merged (3 m: distant "
                            "cameras' estimates are often 1-2 m off with honest covariances, measured)", gt=0)
    joint: bool = p(False, "-", "fuse by joint least squares over all cameras' keypoints")
    gate: float = p(3.0, "-", "with 3+ cameras, estimates whose Mahalanobis distance to the cluster's "
                    "medoid (multivariate median) exceeds this are left out of the fused mean", gt=0)
    fps: float = p(0.0, "Hz", "camera frame rate setting the window; 0 = from the data (median frame spacing)", ge=0)
    max_latency: float = p(0.5, "s", "aggregate: a time window waits at most this long (wall clock) for "
                           "late cameras once another camera has moved past it", ge=0)
    joint_height: bool = p(True, "-", "joint: also solve the person height when 2+ cameras see them")
    common_sigma: float = p(0.03, "m", "error shared by all cameras (pose, sway, body model) added to the fused "
                            "covariance; 0.03 makes the fused chi^2 honest on the bench scene (measured)", ge=0)
    cluster_sigma: float = p(0.10, "m", "added (per axis) to each estimate's covariance in the clustering "
                             "distance only: per-camera model errors the covariances miss (0.1: +0.09 MODA on "
                             "the bench scenes, measured; people < ~0.8 m apart seen by different single "
                             "cameras then merge)", ge=0)
    reattach: bool = p(True, "-", "join single-camera clusters to the multi-camera cluster whose fused "
                       "estimate they agree with (complete linkage leaves such orphans)")
    anchor_sigma: float = p(0.3, "m", "estimates whose major-axis standard deviation exceeds this are 'weak' "
                            "(not localised along the viewing ray): clustered after the others, joining the "
                            "cluster they agree with (bench scene, measured: 98 % of the estimates with sd <= "
                            "0.3 m lie within 0.5 m of the person, 28 % of those above; 0 = one-stage clustering)",
                            ge=0)
    negative_evidence: bool = p(True, "-", "drop a single-camera cluster that other cameras have in view, large "
                                "and (as far as known) unoccluded but see nobody near, when another camera's "
                                "person is close enough to explain it (needs camera files; fuse/visibility.py)")
    negative_detect_prob: float = p(0.95, "-", "negative evidence: detection probability of a large, unoccluded "
                                    "person (assumed; the simulator misses 1 %)", ge=0, le=1)
    negative_min_px: float = p(30.0, "px", "negative evidence: person height in the image below which nobody is "
                               "expected to be detected (GUIDE: small, distant people)", ge=0)
    negative_full_px: float = p(80.0, "px", "negative evidence: person height from which negative_detect_prob "
                                "applies (linear in between)", ge=0)
    negative_occlusion: float = p(0.3, "-", "negative evidence: prior probability that an occluder unknown to the "
                                  "aggregator blocks a camera's line of sight (assumed, not measured per site)",
                                  ge=0, le=1)
    negative_min_existence: float = p(0.4, "-", "negative evidence: suspect when the probability that every "
                                      "viewing camera misses a real person there is below this (0.4: one clear "
                                      "view suffices; best MODA on both bench scenes, measured)", ge=0, le=1)
    negative_radius: float = p(0.75, "m", "negative evidence: another camera's detection this close to the "
                               "cluster counts as seeing someone there", ge=0)
    negative_explain: float = p(3.0, "m", "negative evidence: a suspect is dropped only when a kept cluster with "
                                "another camera's estimate lies this close (0 = drop unexplained suspects too)", ge=0)
    negative_weak_existence: float = p(0.15, "-", "negative evidence: a weak (anchor_sigma) suspect is dropped "
                                       "even unexplained when its miss probability is below this (0.15: two clear "
                                       "views see nobody; one view is 0.34; 0 = off)", ge=0, le=1)
    negative_track_existence: float = p(1e-5, "-", "negative evidence for tracks: a coasting fused track ends "
                                        "when the product of the per-window miss probabilities at its predicted "
                                        "position falls below this (1e-5: predicted for 10 windows with one clear "
                                        "view, 3 with three; chosen of 1e-2 .. 1e-6 on the two bench scenes, "
                                        "measured; 0 = off)", ge=0, le=1)
    sync_reference: str = p("frame", "-", "Algorithm 1 row 20: 'frame' centres the next window one frame after "
                            "the group's mean time; 'seed' = max(times) + window as printed in seed 000",
                            choices=("frame", "seed"))
    # A message's capture time against the aggregator's receive clock (live input only; issue 17): NTP keeps a
    # LAN's clocks within ~1 ms (RFC 5905 / ntp.org: LAN accuracy ~1 ms, internet tens of ms) and a capture
    # time precedes its arrival, so a time seconds ahead is a wrong clock or a forged message; one such message
    # used to move the time windows past all later traffic.
    max_clock_skew: float = p(2.0, "s", "aggregate: a message whose capture time is more than this ahead of the "
                              "receive clock is dropped and counted as 'bad_time' (clocks must be "
                              "NTP-synchronised, Unix time); 0 = no check (replays stamped with file time)",
                              ge=0, le=86400)
    # Behind: network delay, pose latency, and QoS 1 messages queued by a node while its broker was away (up to
    # 1000 messages = 100 s at 10 fps, fuse/mqtt.py) or kept by the broker for a persistent session.
    max_message_age: float = p(600.0, "s", "aggregate: a message whose capture time is more than this behind the "
                               "receive clock is dropped and counted as 'bad_time'; 0 = no check", ge=0, le=1e9)


@dataclass
class MqttConfig:
    qos: int = p(1, "-", "MQTT quality of service (0, 1, 2)", ge=0, le=2)
    keepalive: float = p(10.0, "s", "MQTT keepalive", ge=0)
    reconnect_min: float = p(0.5, "s", "first reconnect delay; doubles up to reconnect_max", gt=0)
    reconnect_max: float = p(2.0, "s", "longest reconnect delay (2 s: a broker back after an outage is reached "
                             "within 2 s, measured 0.6-0.7 s recovery after a 9 s outage, benchmarks/restart_lag.py; "
                             "the cost is one connection attempt per 2 s per client while it is down)", gt=0)
    max_message_bytes: int = p(1_000_000, "bytes", "larger messages are dropped and counted", ge=1)
    camera_timeout: float = p(2.0, "s", "a camera silent this long is reported as stale", gt=0)
    max_backlog_age: float = p(2.0, "s", "publisher: at each reconnection to the broker, QoS 1/2 messages held in "
                               "the client's queue longer than this are not sent and are counted as 'expired' "
                               "(stale live data: the aggregator would drop them as late, or fuse windows long "
                               "past while fresh frames wait); 0 = send everything queued (recordings)", ge=0)
    flush_timeout: float = p(5.0, "s", "publisher: at the end, wait this long for the broker to acknowledge the "
                             "messages still queued (across reconnections); what is left is counted undelivered",
                             ge=0, le=3600)
    bind_topic: bool = p(True, "-", "aggregate: a message's camera must be the topic level matched by the first "
                         "'+' of the topic filter (occpos/<camera>/people), or a level of the topic when the "
                         "filter has no '+'; else it is dropped and counted as 'identity'")
    cameras: list[str] = p([], "-", "aggregate: the camera ids accepted (others dropped and counted as "
                           "'identity'); empty = any", names=True)
    tls_ca: str = p("", "path", "CA certificate (PEM) verifying the broker; empty = the system's CAs (mqtts://)")
    tls_cert: str = p("", "path", "client certificate (PEM) for brokers requiring one (mutual TLS); empty = none")
    tls_key: str = p("", "path", "private key (PEM, unencrypted) of tls_cert; empty = in tls_cert's file")


@dataclass
class OutputConfig:
    video: bool = p(False, "-", "write an annotated video (annotated.avi, MJPG: stays readable when a run is cut)")
    map: bool = p(True, "-", "write a top-down map PNG (map.png)")
    keypoints: bool = p(False, "-", "also write the keypoints JSONL of the pose stage")


@dataclass
class ZonesConfig:
    """The live zone layer (``track`` / ``aggregate`` ``--zones``): fault causes and outputs (docs/zones_outputs.md)."""

    latency_budget: float = p(0.0, "s", "a frame decided later than this after its capture turns every zone to "
                              "fault (reason 'latency'); 0 = the zone file's response_time", ge=0, le=10)
    measured_latency: bool = p(True, "-", "S uses max(response_time, measured capture-to-decision latency p99) "
                               "once latency_min_frames were measured; false = the zone file's response_time")
    latency_min_frames: int = p(50, "frames", "latencies measured before their p99 may raise S", ge=1)
    coverage_step: float = p(0.1, "m", "grid step of the floor samples around each zone for the coverage check",
                             ge=0.01, le=5)
    coverage_margin_px: float = p(0.0, "px", "a floor point counts as seen this far inside the image border",
                                  ge=0, le=1000)
    mqtt: bool = p(True, "-", "publish zone states, events and a heartbeat on MQTT (track: --zone-broker, else "
                   "--publish's broker; aggregate: its --broker)")
    topic_prefix: str = p("occpos", "-", "MQTT topics PREFIX/zones/NAME/state, PREFIX/zones/events, "
                          "PREFIX/zones/heartbeat, PREFIX/zones/_all/state (last will)")
    heartbeat: float = p(0.5, "s", "period of the MQTT heartbeat PREFIX/zones/heartbeat (at most 1 s)", gt=0, le=1)
    opcua_user: str = p("", "-", "OPC UA user allowed to write ActiveZones; empty = ActiveZones is read-only")
    opcua_password: str = p("", "-", "its password (or OCCPOS_OPCUA_PASSWORD)")
    opcua_anonymous_read: bool = p(True, "-", "anonymous OPC UA clients may read (never write); false = "
                                   "only opcua_user may connect")


@dataclass
class WebConfig:
    """The live console (``--web HOST:PORT``, occpos.app.web)."""

    token_file: str = p("", "path", "file holding the token that write requests (switching the active zones, "
                        "resetting a restart interlock) must send as 'Authorization: Bearer TOKEN' (>= 16 "
                        "characters); empty = the console is read-only (writes refused, 403). A file, not the "
                        "token itself, so that summary.json (which records the config) never holds it")
    video_fps: float = p(10.0, "frames/s", "/video/CAMERA: most JPEG frames per second sent (never more than the "
                         "job's frame rate)", gt=0, le=120)
    jpeg_quality: int = p(75, "-", "/video/CAMERA: JPEG quality (1-100)", ge=1, le=100)
    max_clients: int = p(16, "-", "WebSocket and video clients served at once; more are refused (503)", ge=1,
                         le=1000)
    trail_s: float = p(5.0, "s", "length of each person's trail drawn on the page", ge=0, le=600)
    map_range: float = p(15.0, "m", "the page's camera coverage is drawn out to this floor distance from each "
                         "camera (above the horizon the view never meets the floor)", gt=0, le=1000)


@dataclass
class Config:
    pose: PoseConfig = field(default_factory=PoseConfig)
    estimate: EstimateConfig = field(default_factory=EstimateConfig)
    height: HeightConfig = field(default_factory=HeightConfig)
    track: TrackConfig = field(default_factory=TrackConfig)
    fuse: FuseConfig = field(default_factory=FuseConfig)
    mqtt: MqttConfig = field(default_factory=MqttConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    zones: ZonesConfig = field(default_factory=ZonesConfig)
    web: WebConfig = field(default_factory=WebConfig)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def sections(self) -> list[tuple[str, Any]]:
        """(name, section dataclass) of every section, in schema order."""
        return [(f.name, getattr(self, f.name)) for f in fields(self)]


def _check_type(value: Any, default: Any, where: str) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise InputError(f"{where}: expected true/false, got {value!r}")
        return value
    if isinstance(default, (int, float)) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{where}: expected a number, got {value!r}")
        if isinstance(default, int) and not isinstance(default, bool) and isinstance(value, float):
            if not value.is_integer():
                raise InputError(f"{where}: expected a whole number, got {value!r}")
            return int(value)
        return type(default)(value) if isinstance(default, float) else value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise InputError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(default, list):
        if not isinstance(value, list):
            raise InputError(f"{where}: expected a list, got {value!r}")
        return value
    return value


def _merge(obj: Any, data: dict, source: str, prefix: str = "") -> None:
    known = {f.name: f for f in fields(obj)}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in known:
            raise InputError(f"{source}: unknown config key '{dotted}' (known: {', '.join(known)})")
        current = getattr(obj, key)
        if is_dataclass(current):
            if not isinstance(value, dict):
                raise InputError(f"{source}: {dotted}: expected a mapping of parameters")
            _merge(current, value, source, dotted + ".")
        else:
            setattr(obj, key, _check_type(value, current, f"{source}: {dotted}"))


# rules between two fields of a section: (section, smaller, larger, strictly smaller)
_ORDER: tuple[tuple[str, str, str, bool], ...] = (
    ("height", "min_height", "max_height", True),
    ("track", "low_score", "high_score", False),
    ("fuse", "negative_min_px", "negative_full_px", False),
    ("mqtt", "reconnect_min", "reconnect_max", False),
)


def _list_expected(a: Allowed) -> str:
    """What a list field with range ``a`` expects, in words (e.g. 'empty or 2 finite numbers >= 0')."""
    if a.names:
        return "a list of distinct non-empty strings"
    kind = f"{'whole' if a.whole else 'finite'} numbers{a.bounds()}"
    if a.box:
        return f"empty or [x0, y0, x1, y1], {kind} with x0 < x1 and y0 < y1"
    counts = " or ".join(str(n) for n in a.lengths if n) or "a list of"
    return f"{'empty or ' if 0 in a.lengths else ''}{counts} {kind}"


def _list_ok(value: list, a: Allowed) -> bool:
    """Whether every item of ``value`` is a number within ``a`` and the list has an accepted length and order."""
    if a.lengths and len(value) not in a.lengths:
        return False
    if a.names:
        return all(isinstance(v, str) and v.strip() for v in value) and len(set(value)) == len(value)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return False
    if not all(a.admits(float(v)) and (not a.whole or float(v).is_integer()) for v in value):
        return False
    return not (a.box and len(value) == 4 and not (value[0] < value[2] and value[1] < value[3]))


def _expected(value: Any, a: Allowed) -> str | None:
    """What a field with range ``a`` expects when its (type-checked) ``value`` is outside it, else None."""
    if a.choices:
        return None if value in a.choices else "one of " + ", ".join(repr(c) for c in a.choices)
    if isinstance(value, list):
        return None if _list_ok(value, a) else _list_expected(a)
    if isinstance(value, (int, float)) and not isinstance(value, bool) and not a.admits(float(value)):
        return f"{'a whole' if isinstance(value, int) else 'a finite'} number{a.bounds()}"
    return None


def _check_order(cfg: Config, source: str) -> None:
    """The rules between two fields (:data:`_ORDER`); a broken one raises :class:`InputError` naming both keys."""
    sections = dict(cfg.sections())
    for section, lo, hi, strict in _ORDER:
        a, b = getattr(sections[section], lo), getattr(sections[section], hi)
        if a > b or (strict and a == b):
            raise InputError(f"{source}: {section}.{lo}, {section}.{hi}: expected {lo} {'<' if strict else '<='} "
                             f"{hi}, got {a!r} and {b!r}")


def check_config(cfg: Config, source: str = "<config>") -> Config:
    """``cfg`` itself when every value lies in its field's range (``p(..., ge=0)``; every float finite) and the
    rules between fields hold; else :class:`InputError` ``"<source>: <section.key>: expected ..., got ..."``."""
    for name, sec in cfg.sections():
        for f in fields(sec):
            value = getattr(sec, f.name)
            expected = _expected(value, f.metadata["allowed"])
            if expected is not None:
                raise InputError(f"{source}: {name}.{f.name}: expected {expected}, got {value!r}")
    _check_order(cfg, source)
    return cfg


def config_from_dict(data: dict | None, source: str = "<config>") -> Config:
    """Defaults overridden by ``data``; unknown keys, wrong types and values out of range
    (:func:`check_config`) raise :class:`InputError`."""
    cfg = Config()
    if data:
        if not isinstance(data, dict):
            raise InputError(f"{source}: expected a mapping of sections at the top level")
        _merge(cfg, data, source)
    return check_config(cfg, source)


def load_config(path: str | Path | None) -> Config:
    """Read a YAML config file (or return the defaults for ``None``)."""
    if path is None:
        return Config()
    from occpos.yamlio import read_yaml

    return config_from_dict(read_yaml(path, "config file"), str(path))


def format_config(cfg: Config) -> str:
    """YAML text of ``cfg`` with the unit and help of every parameter as a comment."""
    from occpos.jsonio import to_json

    lines = ["# occpos effective configuration (units in brackets)"]
    for name, sec in cfg.sections():
        lines.append(f"{name}:")
        for f in fields(sec):
            value = to_json(getattr(sec, f.name))
            lines.append(f"  {f.name}: {value}  # [{f.metadata['unit']}] {f.metadata['help']}")
    return "\n".join(lines) + "\n"
