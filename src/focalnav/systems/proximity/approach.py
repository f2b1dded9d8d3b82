"""Proximity system, part 3b: open-loop straight approaches (do the networks measure distance?).

The vehicle is moved along a straight line at a constant speed towards a target (the
container, a wall or a box of the test room), without any controller in the loop, so no
estimate can steer what the camera sees next. :func:`drive_approach` renders the ``ppa``
camera at each 50 Hz step and runs the 40-feature pipeline; the truth is the distance along
each IR sensor's ray to the first surface, IR-dark ones included (what an IR sensor that saw
the container would read). Because the loop is open, any predictor can then be run on the
recorded features (:func:`network_outputs` for the three networks).

:func:`approach_scores` turns a set of approaches into the two numbers that say whether an
output follows distance: the Spearman rank correlation between output and true distance over
the steps whose true distance is within 0.1-0.8 m (the IR range), and the false-alarm rate,
the share of steps with the true distance above 1 m at which the output reads below 0.7 m
(the reactive controller's threshold).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from focalnav.core.errors import InputError
from focalnav.systems.proximity.features import (
    ProximityFeatureConfig,
    ProximityFeatures,
    mask_features,
)
from focalnav.systems.proximity.train import TrainedProximityNet
from focalnav.systems.proximity.trial import IR_NAMES, camera_irradiance
from focalnav.world.scenarios import get_scenario
from focalnav.world.vehicles import VehicleState

#: True-distance window (m) of the Spearman correlation: the IR sensor's range.
SPEARMAN_RANGE_M = (0.1, 0.8)
#: A step is a false alarm if the true distance exceeds FAR_M and the output reads below ALARM_M.
FAR_M = 1.0
ALARM_M = 0.7


@dataclass(frozen=True)
class ApproachCourse:
    """One straight approach: start (x m, y m, yaw rad) in the world frame, speed (m/s), and the
    length driven (m); ``target`` names what it drives at (for tables)."""

    name: str
    target: str
    start: tuple[float, float, float]
    speed: float
    length_m: float

    def __post_init__(self) -> None:
        if not (self.speed > 0 and self.length_m > 0 and all(np.isfinite(self.start))):
            raise InputError(f"approach {self.name}: speed and length must be > 0 and the start finite")


@dataclass(frozen=True, eq=False)
class Approach:
    """One driven approach.

    Attributes
    ----------
    course : ApproachCourse
    timestamps : ndarray (T,) float64, s
    true_distance : ndarray (T, 3) float64, m, along the IR rays to the first surface (IR-dark
        surfaces included; inf: nothing within 5 m)
    features : ndarray (T, 40) float32, the pipeline's vectors
    """

    course: ApproachCourse
    timestamps: np.ndarray
    true_distance: np.ndarray
    features: np.ndarray


def approach_courses(scenario: str = "proximity-test-room-v1", *, quick: bool = False) -> tuple[ApproachCourse, ...]:
    """The fixed approaches of ``proximity-approach-v1``/``-v2`` (set before any result was seen): at
    the container from 2.3 m at headings 0 and +-15 deg, at the north and east walls, and,
    where the room has boxes, at its first box; speeds 0.7 and 1.2 m/s. ``quick`` keeps one
    speed and three approaches."""
    sc = get_scenario(scenario)
    scene = sc.scene(0)
    courses = []
    speeds = (0.7,) if quick else (0.7, 1.2)
    for v in speeds:
        for deg in ((0.0, 15.0) if quick else (0.0, 15.0, -15.0)):
            a = np.deg2rad(deg)
            # start 2.3 m from the container's centre, heading at it
            courses.append(ApproachCourse(f"container/{deg:+.0f}deg/{v}mps", "container",
                                          (-2.3 * np.cos(a), -2.3 * np.sin(a), float(a)), v, 1.75))
        courses.append(ApproachCourse(f"wall-north/{v}mps", "wall", (-1.5, -0.4, np.pi / 2 - 0.3), v, 2.2))
        if not quick:
            courses.append(ApproachCourse(f"wall-east/{v}mps", "wall", (0.8, 1.2, -0.2), v, 1.9))
            boxes = [p for p in scene.primitives if 20 <= getattr(p, "object_id", 0) < 40]
            if boxes:
                bx, by = boxes[0].center[:2]
                d0 = 2.0
                courses.append(ApproachCourse(f"box/{v}mps", "box", (bx - d0, by, 0.0), v, d0 - 0.35))
    return tuple(courses)


#: The held-out approach set of ``proximity-approach-v3`` (issue 24), in
#: ``proximity-test-room-v2``: fixed and committed before any predictor was run on it, after
#: the courses of :func:`approach_courses` had been looked at (they are tuning data since).
#: No heading, start or speed of it appears in :func:`approach_courses`.
HELDOUT_V3_SCENARIO = "proximity-test-room-v2"


def heldout_courses_v3(*, quick: bool = False) -> tuple[ApproachCourse, ...]:
    """The held-out approaches of ``proximity-approach-v3`` in ``proximity-test-room-v2``
    (see :data:`HELDOUT_V3_SCENARIO`): at the container from 2.1 m at headings +-8 and +-25 deg;
    two passes beside it (0.45 m off its centre line, so the container sweeps through the left
    or the right IR ray); at the south and west walls; at the second box; speeds 0.9 and
    1.4 m/s. ``quick`` keeps one speed and three approaches (container +8 deg, a pass, the
    south wall)."""
    sc = get_scenario(HELDOUT_V3_SCENARIO)
    boxes = [p for p in sc.scene(0).primitives if 20 <= getattr(p, "object_id", 0) < 40]
    courses = []
    for v in ((0.9,) if quick else (0.9, 1.4)):
        for deg in ((8.0,) if quick else (8.0, -8.0, 25.0, -25.0)):
            a = np.deg2rad(deg)
            courses.append(ApproachCourse(f"container/{deg:+.0f}deg/{v}mps", "container",
                                          (-2.1 * np.cos(a), -2.1 * np.sin(a), float(a)), v, 1.5))
        # y = +0.45: the container passes on the vehicle's right (right ray); -0.45: on its left
        for y0, side in (((0.45, "right"),) if quick else ((0.45, "right"), (-0.45, "left"))):
            courses.append(ApproachCourse(f"pass-{side}/{v}mps", "container", (-2.2, y0, 0.0), v, 3.0))
        courses.append(ApproachCourse(f"wall-south/{v}mps", "wall", (-0.8, 0.3, -np.pi / 2 + 0.4), v, 2.1))
        if not quick:
            courses.append(ApproachCourse(f"wall-west/{v}mps", "wall", (-1.0, -0.6, np.pi - 0.35), v, 1.75))
            bx, by = boxes[1].center[:2]
            courses.append(ApproachCourse(f"box-2/{v}mps", "box", (bx, by + 2.0, -np.pi / 2), v, 1.4))
    return tuple(courses)


#: The held-out approach set of ``proximity-approach-v4`` (issue 24, third pass), in
#: ``proximity-test-room-v2``: fixed and committed before any predictor ran on it, after v2's and
#: v3's courses had been looked at (both are tuning data since). No heading, start, speed or
#: target face of it appears in :func:`approach_courses` or :func:`heldout_courses_v3`.
HELDOUT_V4_SCENARIO = "proximity-test-room-v2"


def heldout_courses_v4(*, quick: bool = False) -> tuple[ApproachCourse, ...]:
    """The held-out approaches of ``proximity-approach-v4`` in ``proximity-test-room-v2``
    (see :data:`HELDOUT_V4_SCENARIO`): at the container from 1.9 m at headings +-4 and +-18 deg;
    at its far (+x) face from the east side, heading -x; two crossing passes (from y = +-0.7,
    turned 0.15 rad towards the centre line: the container crosses a side ray and leaves it
    0.4 m beside the vehicle); at the north wall head-on and the east wall slightly skewed; at
    the first box from -y; speeds 0.8 and 1.1 m/s. ``quick`` keeps one speed and three
    approaches (container +4 deg, a crossing pass, the north wall)."""
    sc = get_scenario(HELDOUT_V4_SCENARIO)
    boxes = [p for p in sc.scene(0).primitives if 20 <= getattr(p, "object_id", 0) < 40]
    courses = []
    for v in ((0.8,) if quick else (0.8, 1.1)):
        for deg in ((4.0,) if quick else (4.0, -4.0, 18.0, -18.0)):
            a = np.deg2rad(deg)
            courses.append(ApproachCourse(f"container/{deg:+.0f}deg/{v}mps", "container",
                                          (-1.9 * np.cos(a), -1.9 * np.sin(a), float(a)), v, 1.35))
        if not quick:
            courses.append(ApproachCourse(f"container-east/{v}mps", "container", (2.0, 0.08, np.pi), v, 1.4))
        # y0 = +0.7 turning right (-0.15 rad): the container comes in on the vehicle's right
        for y0, side in (((0.7, "right"),) if quick else ((0.7, "right"), (-0.7, "left"))):
            courses.append(ApproachCourse(f"cross-{side}/{v}mps", "container",
                                          (-2.1, y0, -0.15 if y0 > 0 else 0.15), v, 3.2))
        courses.append(ApproachCourse(f"wall-north-head-on/{v}mps", "wall", (0.6, 0.3, np.pi / 2), v, 1.3))
        if not quick:
            courses.append(ApproachCourse(f"wall-east-skew/{v}mps", "wall", (0.9, -0.3, 0.12), v, 1.65))
            bx, by = boxes[0].center[:2]
            courses.append(ApproachCourse(f"box-1-south/{v}mps", "box", (bx, by - 1.75, np.pi / 2), v, 1.1))
    return tuple(courses)


#: The held-out approach set of a future ``proximity-approach-v5`` (issue 24, fourth pass): drawn
#: by :func:`heldout_courses_v5` from a seeded distribution written down (its docstring) and
#: committed before anything but the acceptance ray casts ran on it; for scoring networks
#: retrained on near-obstacle views. No predictor has run on it.
HELDOUT_V5_SCENARIO = "proximity-test-room-v2"
HELDOUT_V5_SEED = 2430
#: Half-width (m) of the corridor a course's path must keep clear of anything but its target.
_V5_CLEAR_M = 0.15


def _v5_targets(scene):
    """(name, kind, object id, face centre xy, face direction xy, half-width m, inward normal
    angle rad) of every face of the container and of each box (four sides each), and of the four
    walls' inner faces; a point on a face is ``centre + u * half * direction``, u in [-1, 1]."""
    from focalnav.world.scene import Box

    out = []
    by_id = {p.object_id: p for p in scene.primitives if isinstance(p, Box)}
    for oid, label, kind in ((40, "container", "container"), (20, "box-1", "box"), (21, "box-2", "box")):
        b = by_id[oid]
        c, (hx, hy) = np.asarray(b.center[:2]), np.asarray(b.size[:2]) / 2
        cy, sn = np.cos(b.yaw), np.sin(b.yaw)
        ex, ey = np.array([cy, sn]), np.array([-sn, cy])  # the box's own axes
        for side, n, t, half in (("west", -ex, ey, hy), ("east", ex, ey, hy), ("south", -ey, ex, hx),
                                 ("north", ey, ex, hx)):
            centre = c + n * (hx if side in ("west", "east") else hy)
            out.append((f"{label}-{side}", kind, oid, centre, t, float(half), float(np.arctan2(-n[1], -n[0]))))
    # ang: the heading that drives at the face (north wall: +y)
    for oid, side, p0, t, half, ang in ((10, "north", (0.0, 2.0), (1, 0), 2.5, np.pi / 2),
                                        (11, "south", (0.0, -2.0), (1, 0), 2.5, -np.pi / 2),
                                        (12, "east", (3.0, 0.0), (0, 1), 1.5, 0.0),
                                        (13, "west", (-3.0, 0.0), (0, 1), 1.5, np.pi)):
        out.append((f"wall-{side}", "wall", oid, np.array(p0, float), np.array(t, float), half, float(ang)))
    return out


def heldout_courses_v5(*, quick: bool = False) -> tuple[ApproachCourse, ...]:
    """The held-out approaches for a future ``proximity-approach-v5`` in ``proximity-test-room-v2``,
    drawn from ``SeedSequence(HELDOUT_V5_SEED)`` by this distribution (written before drawing):

    - targets: 16 faces: the container's and each box's four sides (west, east, south, north in
      the box's own frame) and the four walls' inner faces; two rounds, each over the faces in a
      seeded random order, one course per face and round (stratified: every face that can be
      approached gets two, so the boxes are seen from each open side);
    - per course: aim point uniform over the face's middle 60 % (u in [-0.6, 0.6] of its
      half-width; walls: of 2.5 m / 1.5 m either side of the centre); heading the face's inward
      normal plus uniform +-20 deg; start 1.3-2.2 m (uniform) back from the aim point along the
      heading; speed uniform 0.7-1.4 m/s rounded to 0.05; the course ends 0.3 m before the aim
      point;
    - accepted only if the start is >= 0.3 m inside the walls and off every obstacle, and rays at
      the IR height from the start along the heading, through the path's centre and 0.15 m to
      either side, meet nothing but the target before the course's end + 0.3 m; else the face's
      next draw (at most 200; a face beside a wall never passes and gets none: box 1 east and
      north, box 2 east and south).

    ``quick`` keeps the first three. Same result on every call (seeded)."""
    from focalnav.world.rangecast import RangeCaster

    sc = get_scenario(HELDOUT_V5_SCENARIO)
    scene = sc.scene(0)
    caster = RangeCaster(scene)
    targets = _v5_targets(scene)
    footprints = [(p, np.asarray(p.center[:2]), np.asarray(p.size[:2]) / 2 + 0.3) for p in scene.boxes
                  if p.object_id >= 20]
    z = next(m for m in sc.sensors if m.name == "ir-centre").sensor2body.translation[2]
    rng = np.random.default_rng(np.random.SeedSequence(HELDOUT_V5_SEED))
    courses: list[ApproachCourse] = []
    for _round in range(2):
        for index in rng.permutation(len(targets)):
            name, kind, oid, face, along, half, normal = targets[int(index)]
            own = RangeCaster(replace(scene, primitives=tuple(p for p in scene.primitives
                                                              if getattr(p, "object_id", 0) == oid)))
            for _ in range(200):
                u, dheading, dist, speed = (rng.uniform(-0.6, 0.6), rng.uniform(-20.0, 20.0), rng.uniform(1.3, 2.2),
                                            rng.uniform(0.7, 1.4))
                heading = normal + np.deg2rad(dheading)
                fwd = np.array([np.cos(heading), np.sin(heading)])
                start = face + u * half * along - dist * fwd
                length = dist - 0.3
                if abs(start[0]) > 3.0 - 0.3 or abs(start[1]) > 2.0 - 0.3:
                    continue
                if any(np.all(np.abs(np.array([[np.cos(b.yaw), np.sin(b.yaw)], [-np.sin(b.yaw), np.cos(b.yaw)]])
                                     @ (start - c)) < h) for b, c, h in footprints):
                    continue
                # nothing but the target in the path: each ray's hit is the target's own or beyond
                side = np.array([-fwd[1], fwd[0]])
                origins = np.array([[*(start + k * _V5_CLEAR_M * side), z] for k in (-1, 0, 1)])
                dirs = np.tile([fwd[0], fwd[1], 0.0], (3, 1))
                hit = caster.distances(origins, dirs, skip_ground=True)
                mine = own.distances(origins, dirs, skip_ground=True)
                if not np.all((hit >= length + 0.3 - 1e-9) | np.isclose(hit, mine)):
                    continue
                v = round(speed * 20) / 20
                courses.append(ApproachCourse(f"{name}/{len(courses):02d}/{v:.2f}mps", kind,
                                              (float(start[0]), float(start[1]), float(heading)), v, float(length)))
                break
    return tuple(courses[:3] if quick else courses)


def _ir_rays(scenario, body2world):
    mounts = {m.name: m for m in scenario.sensors}
    poses = [body2world.compose(mounts[n].sensor2body) for n in IR_NAMES]
    return np.array([p.translation for p in poses]), np.array([p.rotation[:, 0] for p in poses])


def drive_approach(course: ApproachCourse, *, scenario: str = "proximity-test-room-v1", rate_hz: float = 50.0,
                   seed: int = 0, error: int = 0, feature_config: ProximityFeatureConfig | None = None) -> Approach:
    """Drive ``course`` in ``scenario`` (layout ``seed``) and record features and truth. The
    chip's noise (``error`` level) is drawn from ``seed``."""
    from focalnav.world.rangecast import RangeCaster

    sc = get_scenario(scenario)
    scene = sc.scene(seed)
    caster = RangeCaster(scene)
    cam = next(m for m in sc.cameras if m.name == "ppa")
    pipeline = ProximityFeatures(feature_config, error=error)
    pipeline.reset(seed=seed)
    n = int(np.floor(course.length_m / course.speed * rate_hz)) + 1
    x0, y0, yaw = course.start
    ts, truth, feats = [], [], []
    for k in range(n):
        t = k / rate_hz
        s = course.speed * t
        st = VehicleState(position=(x0 + s * np.cos(yaw), y0 + s * np.sin(yaw), 0.0), yaw=yaw)
        irr = camera_irradiance(sc, cam, st.body2world, t, seed=seed)  # no colour image: unused
        v = pipeline.step(irr).vector
        o, d = _ir_rays(sc, st.body2world)
        ts.append(t)
        truth.append(caster.distances(o, d, max_distance=5.0, skip_ground=True))
        feats.append(np.asarray(v, np.float32))
    return Approach(course, np.array(ts), np.array(truth), np.array(feats))


def network_outputs(models: Sequence[TrainedProximityNet], approach: Approach) -> np.ndarray:
    """(T, 3) float64, m: the three networks (left, centre, right), run from a fresh state over
    the approach's features (what they would have read in the loop: the loop is open)."""
    nets = tuple(models)
    if [m.side for m in nets] != ["left", "centre", "right"]:
        raise InputError("models must be three networks with sides left, centre, right")
    x = np.asarray(approach.features, dtype=np.float64)[None]
    return np.column_stack([m.net.forward(mask_features(x, m.mask))[0, :, 0] for m in nets])


@dataclass(frozen=True)
class ApproachScores:
    """Scores of one output column over a set of approaches.

    Attributes
    ----------
    spearman : rank correlation of output and true distance over the steps with true distance
        in :data:`SPEARMAN_RANGE_M` (NaN if fewer than 3 such steps or a constant output;
        1 = the output orders those steps exactly as the distance does)
    false_alarm_rate : share of the steps with true distance > :data:`FAR_M` whose output is
        below :data:`ALARM_M` (NaN without such steps)
    n_in_range, n_far : the step counts behind them
    mean_output_in_range, mean_output_far : mean output (m) on those steps
    """

    spearman: float
    false_alarm_rate: float
    n_in_range: int
    n_far: int
    mean_output_in_range: float
    mean_output_far: float


def approach_scores(approaches: Sequence[Approach], outputs: Sequence[np.ndarray], column: int) -> ApproachScores:
    """:class:`ApproachScores` of column ``column`` (0 left, 1 centre, 2 right) of ``outputs``
    (one (T_i, 3) array of metres per approach), pooled over ``approaches``."""
    from scipy.stats import spearmanr

    if not approaches or len(outputs) != len(approaches):
        raise InputError(f"need one output array per approach, got {len(outputs)} for {len(approaches)}")
    out = np.concatenate([np.asarray(o, np.float64)[:, column] for o in outputs])
    true = np.concatenate([a.true_distance[:, column] for a in approaches])
    lo, hi = SPEARMAN_RANGE_M
    near = (true >= lo) & (true <= hi)
    far = true > FAR_M
    rho = float("nan")
    if near.sum() >= 3 and np.ptp(out[near]) > 0 and np.ptp(true[near]) > 0:
        rho = float(spearmanr(out[near], true[near]).statistic)
    return ApproachScores(
        spearman=rho, false_alarm_rate=float(np.mean(out[far] < ALARM_M)) if far.any() else float("nan"),
        n_in_range=int(near.sum()), n_far=int(far.sum()),
        mean_output_in_range=float(out[near].mean()) if near.any() else float("nan"),
        mean_output_far=float(out[far].mean()) if far.any() else float("nan"))


__all__ = [
    "ALARM_M",
    "FAR_M",
    "HELDOUT_V3_SCENARIO",
    "HELDOUT_V4_SCENARIO",
    "HELDOUT_V5_SCENARIO",
    "HELDOUT_V5_SEED",
    "SPEARMAN_RANGE_M",
    "Approach",
    "ApproachCourse",
    "ApproachScores",
    "approach_courses",
    "approach_scores",
    "drive_approach",
    "heldout_courses_v3",
    "heldout_courses_v4",
    "heldout_courses_v5",
    "network_outputs",
]
