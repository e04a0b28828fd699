"""Animations of the arm from a run's results file: watch it babble, fail and learn to reach.

``cosim animate RESULTS_DIR [--from S] [--to S] [--speed X] [--out FILE.mp4|FILE.gif] [--fps N]``
draws, frame by frame, the two segments, the six muscles (lines between their insertion points,
coloured by the activation α or the tension), the current target (which is also the hand
position S_P asks for: the experiment builds each S_P pattern from the plant's II afferents at
rest with the hand on the target), a fading hand trail, the time, the phase (``training 3/16``,
``center-out 12/48``) and the hand–target distance.

Where the muscles come from. ``run.h5`` records the joint angles but not the insertion points;
``meta["geometry"]`` holds the rest pose (shoulder, elbow, hand, the 6 insertion-point pairs).
Each insertion point is fixed to the trunk, the upper arm or the forearm; :func:`muscle_attachments`
finds which by matching the distances the three choices predict to the recorded ``length_i``
(arm6's muscle length is the distance between insertion points), or, where no choice matches
(arm26's lengths come from moment-arm polynomials) or nothing is recorded, by which segment is
nearest. Every row's points then follow from q by rigid motion.
A plant that records its insertion points as plant signals (``prox_x_i``, ..., ``dist_y_i``) is
drawn from those; a plant that gives none (NaN or absent) is drawn schematically, each muscle
alongside the segments it spans (:data:`SCHEMATIC_POINTS`).

Rendering: Agg on a ``Figure`` (no pyplot, no display), the static parts drawn once and each
frame blitted (restore the background, redraw the moving artists), which keeps the cost near
10–20 ms a frame. Output: MP4 (H.264) through the ffmpeg binary of ``imageio-ffmpeg`` when it is
available, else an animated GIF through Pillow, from the same frames. GIF frame durations are
multiples of 10 ms; they are rounded cumulatively so the clip's total length stays exact, and
Pillow merges frames identical to the previous one (their durations add up).

:func:`write_run_clips` writes the two clips of a results folder (the first training
presentations, the last center-out round); :func:`add_animate_parser` adds the subcommand.
"""
from __future__ import annotations

import logging
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import LinearSegmentedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..core.metrics import presentation_rows
from ..core.record import RunFileError, load_run

log = logging.getLogger(__name__)

N_MUSCLES = 6
FPS = 30
FIGSIZE_IN = (7.2, 6.4)   # 720 x 640 px at DPI: both multiples of 16, as H.264 macro blocks want
DPI = 100
DEFAULT_WINDOW_S = 30.0
TRAIL_S = 1.5
#: Colour of the hand marker: used by nothing else in a frame, so the hand can be found in pixels.
HAND_COLOR = "#00b0f0"
TRAIL_COLOR = (0.45, 0.25, 0.65)
MUSCLE_CMAP = LinearSegmentedColormap.from_list(
    "muscle_drive", ["#a9bcd0", "#f4a261", "#d62828", "#6a040f"])
SEGMENTS = ("trunk", "upper arm", "forearm")
#: Candidate (proximal, distal) segments of a muscle: a muscle spans at least one joint.
ATTACHMENTS = (("trunk", "upper arm"), ("trunk", "forearm"), ("upper arm", "forearm"))
#: Schematic insertion points for a plant without any: per muscle (brain order: biceps, anterior
#: deltoid, posterior deltoid, triceps, brachialis, monoarticular triceps), (segment, along,
#: across) for the proximal then the distal point, in fractions of the segment's length; "across"
#: is positive on the flexor side (left of the segment's direction). These are arm6's points
#: (notes 1.2) divided by its 0.3 m segments, so the roles look familiar on any arm.
SCHEMATIC_POINTS = (
    (("trunk", -0.033, 0.133), ("forearm", 0.100, 0.033)),
    (("trunk", 0.000, 0.167), ("upper arm", 0.333, 0.133)),
    (("trunk", 0.033, -0.167), ("upper arm", 0.367, -0.133)),
    (("trunk", 0.000, -0.133), ("forearm", -0.100, 0.000)),
    (("upper arm", 0.667, 0.067), ("forearm", 0.100, 0.033)),
    (("upper arm", 0.667, -0.067), ("forearm", -0.100, 0.000)),
)


class AnimationError(ValueError):
    """The results cannot be animated as asked (no plant signals, empty window, ...); the message
    says why in one line."""


# --------------------------------------------------------------------------------------------
# What to draw: the arm's points, muscle drive, target and phase for every recorded row
# --------------------------------------------------------------------------------------------
@dataclass
class ArmTrack:
    """Everything a frame draws, one entry per recorded row of the animated window."""

    t: np.ndarray               # (n,) simulated time (s)
    shoulder: np.ndarray        # (2,)
    elbow: np.ndarray           # (n, 2)
    hand: np.ndarray            # (n, 2) the recorded hand position (m)
    muscles: np.ndarray         # (n, 6, 2, 2) proximal and distal point of each muscle (m)
    drive: np.ndarray           # (n, 6) α (0..1) or tension (N) of each muscle
    drive_label: str            # colour bar label, with its unit
    drive_norm: Normalize
    target: np.ndarray          # (n, 2) target of the presentation the row belongs to (NaN: none)
    phase_label: list[str]      # (n,) "training 3/16", "center-out 5/48: reach to target 2", ...
    muscle_source: str          # "recorded", "rest pose + joint angles" or "schematic"


def _rotate(points: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate (..., 2) points by ``angle`` (broadcast over the leading axes)."""
    c, s = np.cos(angle), np.sin(angle)
    x, y = points[..., 0], points[..., 1]
    return np.stack([c * x - s * y, s * x + c * y], axis=-1)


@dataclass(frozen=True)
class RestPose:
    """The rest-pose geometry of ``meta["geometry"]``: segment angles and lengths."""

    shoulder: np.ndarray
    elbow: np.ndarray
    hand: np.ndarray
    upper_angle: float   # world angle of the upper arm (= q_shoulder at rest)
    fore_angle: float    # world angle of the forearm (= q_shoulder + q_elbow at rest)

    @property
    def lengths(self) -> tuple[float, float]:
        return (float(np.linalg.norm(self.elbow - self.shoulder)),
                float(np.linalg.norm(self.hand - self.elbow)))

    @classmethod
    def from_geometry(cls, geometry: dict) -> RestPose | None:
        try:
            s, e, h = (np.asarray(geometry[k], dtype=float) for k in ("shoulder", "elbow", "hand"))
        except (KeyError, TypeError, ValueError):
            return None
        if not (s.shape == e.shape == h.shape == (2,) and np.isfinite([s, e, h]).all()):
            return None
        if np.linalg.norm(e - s) < 1e-9 or np.linalg.norm(h - e) < 1e-9:
            return None
        return cls(s, e, h, math.atan2(*(e - s)[::-1]), math.atan2(*(h - e)[::-1]))

    def to_local(self, segment: str, point) -> np.ndarray:
        """A rest-pose world point in the frame of ``segment`` (trunk: the upper arm's rest frame)."""
        p = np.asarray(point, dtype=float)
        if segment == "forearm":
            return _rotate(p - self.elbow, -self.fore_angle)
        return _rotate(p - self.shoulder, -self.upper_angle)

    def place(self, segment: str, local: np.ndarray, q1: np.ndarray, q12: np.ndarray,
              elbow: np.ndarray) -> np.ndarray:
        """World positions (n, 2) of a segment-frame point for joint angles q1, q1 + q2 (n,)."""
        if segment == "trunk":
            world = self.shoulder + _rotate(local, np.asarray(self.upper_angle))
            return np.broadcast_to(world, (q1.size, 2))
        if segment == "upper arm":
            return self.shoulder + _rotate(np.broadcast_to(local, (q1.size, 2)), q1)
        return elbow + _rotate(np.broadcast_to(local, (q1.size, 2)), q12)


def _distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    u = float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + u * ab)))


#: A length fit is trusted when its RMS error is below this fraction of the mean recorded length
#: (arm6: ~1e-7); a plant whose "length" is not the insertion-point distance (arm26's Hill lengths
#: from polynomial moment arms) falls back to the nearest-segment rule.
LENGTH_FIT_TOLERANCE = 0.02


def _nearest_segments(rest: RestPose, prox, dist) -> tuple[str, str]:
    """A proximal point within a third of the upper arm from the shoulder is on the trunk, else on
    the upper arm; a distal point is on the forearm unless the upper arm is strictly nearer (and
    the proximal point is on the trunk: a muscle spans a joint)."""
    upper_length = rest.lengths[0]
    along = float(np.dot(prox - rest.shoulder, rest.elbow - rest.shoulder)) / upper_length
    prox_seg = "trunk" if along < upper_length / 3 else "upper arm"
    on_upper = _distance_to_segment(dist, rest.shoulder, rest.elbow)
    on_fore = _distance_to_segment(dist, rest.elbow, rest.hand)
    dist_seg = "upper arm" if on_upper < on_fore and prox_seg == "trunk" else "forearm"
    return prox_seg, dist_seg


def muscle_attachments(rest: RestPose, rest_muscles, q1=None, q2=None, lengths=None):
    """(proximal segment, distal segment) of each muscle's insertion points.

    With joint angles and recorded muscle lengths (n, 6), a muscle gets the candidate of
    :data:`ATTACHMENTS` whose predicted point distances match its lengths best (RMS), if that
    match is within :data:`LENGTH_FIT_TOLERANCE`; otherwise (or without lengths) the nearest
    segments (:func:`_nearest_segments`).
    """
    rest_muscles = np.asarray(rest_muscles, dtype=float)
    chosen = [_nearest_segments(rest, prox, dist) for prox, dist in rest_muscles]
    if q1 is None or q2 is None or lengths is None or not np.isfinite(lengths).any():
        return chosen
    q12 = q1 + q2
    elbow = rest.shoulder + rest.lengths[0] * np.column_stack([np.cos(q1), np.sin(q1)])
    for i, (prox, dist) in enumerate(rest_muscles):
        errors = []
        for prox_seg, dist_seg in ATTACHMENTS:
            a = rest.place(prox_seg, rest.to_local(prox_seg, prox), q1, q12, elbow)
            b = rest.place(dist_seg, rest.to_local(dist_seg, dist), q1, q12, elbow)
            predicted = np.linalg.norm(b - a, axis=1)
            errors.append(np.sqrt(np.nanmean((predicted - lengths[:, i]) ** 2)))
        best = int(np.nanargmin(errors))
        if errors[best] <= LENGTH_FIT_TOLERANCE * np.nanmean(np.abs(lengths[:, i])):
            chosen[i] = ATTACHMENTS[best]
    return chosen


def _signal_or_none(run, name: str, rows: slice):
    if name not in run.plant_signal_names:
        return None
    values = run.signal(name)[rows].astype(float)
    return values if np.isfinite(values).any() else None


def _recorded_muscles(run, rows: slice):
    """(n, 6, 2, 2) insertion points recorded as plant signals, or None if any are absent/NaN."""
    names = [f"{k}_{i}" for i in range(N_MUSCLES) for k in ("prox_x", "prox_y", "dist_x", "dist_y")]
    if not all(n in run.plant_signal_names for n in names):
        return None
    points = np.stack([run.signal(n)[rows] for n in names], axis=-1).astype(float)
    if not np.isfinite(points).all():
        return None
    return points.reshape(-1, N_MUSCLES, 2, 2)


def _schematic_muscles(rest: RestPose, q1, q12, elbow, lengths) -> np.ndarray:
    scale = {"trunk": lengths[0], "upper arm": lengths[0], "forearm": lengths[1]}
    out = np.empty((q1.size, N_MUSCLES, 2, 2))
    for i, ends in enumerate(SCHEMATIC_POINTS):
        for j, (segment, along, across) in enumerate(ends):
            local = np.array([along * scale[segment], across * lengths[0]])
            out[:, i, j] = rest.place(segment, local, q1, q12, elbow)
    return out


def _phase_labels(run) -> list[str]:
    """One label per presentation, counting within its phase: training n/N, center-out n/N."""
    stage = run.meta.get("stage")
    prefix = f"{stage}: " if stage else ""
    n_train = sum(p["phase"] == "train" for p in run.presentations)
    n_reach = sum(p["phase"] == "target" for p in run.presentations)
    labels, train_seen, reach_seen = [], 0, 0
    for p in run.presentations:
        if p["phase"] == "train":
            train_seen += 1
            labels.append(f"{prefix}training {train_seen}/{n_train}")
        elif p["phase"] == "center":
            # the hold at the center precedes reach number reach_seen + 1
            labels.append(f"{prefix}center-out {min(reach_seen + 1, max(n_reach, 1))}/{n_reach}: "
                          "hold at center")
        else:
            reach_seen += 1
            labels.append(f"{prefix}center-out {reach_seen}/{n_reach}: reach to target "
                          f"{p['target_id']}")
    return labels


def arm_track(run, t_from: float, t_to: float, color_by: str = "alpha") -> ArmTrack:
    """The rows of ``run`` with ``t_from <= t <= t_to``, ready to draw (see :class:`ArmTrack`)."""
    if color_by not in ("alpha", "tension"):
        raise AnimationError(f"colour muscles by 'alpha' or 'tension', not {color_by!r}")
    missing = [n for n in ("hand_x", "hand_y") if n not in run.plant_signal_names]
    if missing or run.t.size == 0:
        what = f"no plant signals {', '.join(missing)}" if missing else "no recorded rows"
        raise AnimationError(f"{run.path or 'the run'} has {what}: nothing to animate")
    start, stop = np.searchsorted(run.t, [t_from, t_to], side="left")
    stop = max(stop, np.searchsorted(run.t, t_to, side="right"))
    if stop - start < 1:
        raise AnimationError(f"no recorded rows between {t_from:g} s and {t_to:g} s "
                             f"(the run covers {run.t[0]:g}–{run.t[-1]:g} s)")
    rows = slice(int(start), int(stop))
    t = run.t[rows].astype(float)
    hand = run.hand[rows].astype(float)

    geometry = run.meta.get("geometry") or {}
    rest = RestPose.from_geometry(geometry)
    if rest is None:
        link = run.meta.get("link_lengths") or (0.3, 0.3)
        rest = RestPose.from_geometry({"shoulder": (0.0, 0.0), "elbow": (link[0], 0.0),
                                       "hand": (link[0], link[1])})
    lengths = rest.lengths
    q1, q2 = _signal_or_none(run, "q_shoulder", rows), _signal_or_none(run, "q_elbow", rows)
    if q1 is None or q2 is None:
        q1, q2 = _inverse_kinematics(hand - rest.shoulder, *lengths)
    q12 = q1 + q2
    elbow_x, elbow_y = _signal_or_none(run, "elbow_x", rows), _signal_or_none(run, "elbow_y", rows)
    if elbow_x is not None and elbow_y is not None:
        elbow = np.column_stack([elbow_x, elbow_y])
    else:
        elbow = rest.shoulder + lengths[0] * np.column_stack([np.cos(q1), np.sin(q1)])

    muscles = _recorded_muscles(run, rows)
    source = "recorded"
    rest_muscles = np.asarray(geometry.get("muscles") or [], dtype=float)
    if muscles is None and rest_muscles.shape == (N_MUSCLES, 2, 2) and np.isfinite(rest_muscles).all():
        recorded_lengths = [_signal_or_none(run, f"length_{i}", slice(None)) for i in range(N_MUSCLES)]
        fit = None
        if all(x is not None for x in recorded_lengths) and "q_shoulder" in run.plant_signal_names:
            every = max(1, run.t.size // 2000)   # 2,000 rows spread over the run settle the choice
            fit = dict(q1=run.signal("q_shoulder")[::every].astype(float),
                       q2=run.signal("q_elbow")[::every].astype(float),
                       lengths=np.column_stack(recorded_lengths)[::every])
        attachments = muscle_attachments(rest, rest_muscles, **(fit or {}))
        muscles = np.empty((t.size, N_MUSCLES, 2, 2))
        for i, ((prox, dist), (prox_seg, dist_seg)) in enumerate(zip(rest_muscles, attachments)):
            muscles[:, i, 0] = rest.place(prox_seg, rest.to_local(prox_seg, prox), q1, q12, elbow)
            muscles[:, i, 1] = rest.place(dist_seg, rest.to_local(dist_seg, dist), q1, q12, elbow)
        source = "rest pose + joint angles"
    elif muscles is None:
        muscles = _schematic_muscles(rest, q1, q12, elbow, lengths)
        source = "schematic"

    drive, label, norm = _muscle_drive(run, rows, color_by)
    target = np.full((t.size, 2), np.nan)
    which = np.full(t.size, -1)
    for k, r in enumerate(presentation_rows(run)):
        lo, hi = max(r.start, rows.start), min(r.stop, rows.stop)
        if hi > lo:
            which[lo - rows.start:hi - rows.start] = k
    # a row stamped exactly t_end closes its presentation's last block: show it with that one
    for k, p in enumerate(run.presentations):
        closing = (which < 0) & (t > p["t_start"]) & (t <= p["t_end"])
        which[closing] = k
    for k in np.unique(which[which >= 0]):
        target[which == k] = run.presentations[k]["target_xy"]
    labels = _phase_labels(run)
    phase_label = [labels[k] if k >= 0 else "between presentations" for k in which]
    return ArmTrack(t=t, shoulder=rest.shoulder, elbow=elbow, hand=hand, muscles=muscles,
                    drive=drive, drive_label=label, drive_norm=norm, target=target,
                    phase_label=phase_label, muscle_source=source)


def _inverse_kinematics(xy: np.ndarray, l1: float, l2: float):
    """Elbow-up joint angles for hand positions relative to the shoulder (cosim.core.plant's branch)."""
    r2 = np.sum(xy ** 2, axis=1)
    cos_inner = np.clip((l1 * l1 + l2 * l2 - r2) / (2 * l1 * l2), -1.0, 1.0)
    q2 = np.pi - np.arccos(cos_inner)
    r = np.sqrt(np.maximum(r2, 1e-12))
    q1 = np.arctan2(xy[:, 1], xy[:, 0]) - np.arcsin(np.clip(l2 / r * np.sin(q2), -1.0, 1.0))
    return q1, q2


def _muscle_drive(run, rows: slice, color_by: str):
    """(n, 6) colour values, the colour-bar label and its normalisation."""
    if color_by == "tension":
        names = [f"tension_{i}" for i in range(N_MUSCLES)]
        if not all(n in run.plant_signal_names for n in names):
            raise AnimationError("the run records no muscle tensions (tension_0..5); "
                                 "colour by alpha instead")
        whole = np.column_stack([run.signal(n) for n in names]).astype(float)
        top = float(np.nanpercentile(whole, 99)) if np.isfinite(whole).any() else 1.0
        return whole[rows], "muscle tension (N)", Normalize(0.0, max(top, 1e-9))
    # the α the muscles receive when the plant records it, else the brain's α units
    for names in ([f"alpha_{i}" for i in range(N_MUSCLES)], [f"alpha{i}" for i in range(N_MUSCLES)]):
        if all(n in run.plant_signal_names for n in names):
            values = np.column_stack([run.signal(n)[rows] for n in names])
            break
        if all(run.has_unit(n) for n in names):
            values = np.column_stack([run.unit(n)[rows] for n in names])
            break
    else:
        values = np.zeros((rows.stop - rows.start, N_MUSCLES))
        log.warning("the run records no α (alpha_i signals or alpha units); muscles drawn at 0")
    return values.astype(float), "activation α (dimensionless)", Normalize(0.0, 1.0)


# --------------------------------------------------------------------------------------------
# Drawing: static background once, moving artists blitted per frame
# --------------------------------------------------------------------------------------------
def frame_count(duration_s: float, speed: float, fps: float) -> int:
    """Frames of a clip showing ``duration_s`` simulated seconds at ``speed`` × real time."""
    return max(1, int(math.floor(duration_s / speed * fps + 1e-9)))


class ArmAnimation:
    """Frames of the arm for an :class:`ArmTrack`: ``frame(k)`` returns frame k as (H, W, 3) uint8.

    Frame k shows the last recorded row at or before ``t_from + k * speed / fps``. The figure,
    its axes (``axes``, whose ``transData`` maps metres to display pixels, origin bottom left) and
    the moving artists are built once; each frame restores the background and redraws only what
    moves.
    """

    def __init__(self, track: ArmTrack, *, t_from: float, speed: float = 1.0, fps: float = FPS,
                 n_frames: int | None = None, trail_s: float = TRAIL_S, title: str = ""):
        self.track = track
        self.t_from, self.speed, self.fps = float(t_from), float(speed), float(fps)
        span = track.t[-1] - self.t_from
        self.n_frames = n_frames if n_frames is not None else frame_count(max(span, 0.0), speed, fps)
        self.trail_rows = max(2, int(round(trail_s / max(np.median(np.diff(track.t)), 1e-6)))
                              if track.t.size > 1 else 2)
        self.figure = Figure(figsize=FIGSIZE_IN, dpi=DPI)
        self.canvas = FigureCanvasAgg(self.figure)
        self._build(title)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(self.figure.bbox)

    # -- layout ---------------------------------------------------------------------------------
    def _build(self, title: str) -> None:
        track, fig = self.track, self.figure
        ax = fig.add_axes((0.11, 0.2, 0.64, 0.66))
        self.axes = ax
        points = np.concatenate([track.hand, track.elbow, track.muscles.reshape(-1, 2),
                                 track.shoulder[None], track.target[np.isfinite(track.target[:, 0])]])
        lo, hi = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
        center, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2 + 0.03, 0.1)
        ax.set_xlim(center[0] - half, center[0] + half)
        ax.set_ylim(center[1] - half, center[1] + half)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(color="0.92", lw=0.6)
        ax.set_axisbelow(True)
        if title:
            fig.text(0.11, 0.97, title, ha="left", va="top", fontsize=9, color="0.3")

        cax = fig.add_axes((0.8, 0.2, 0.03, 0.66))
        from matplotlib.cm import ScalarMappable

        fig.colorbar(ScalarMappable(norm=track.drive_norm, cmap=MUSCLE_CMAP), cax=cax,
                     label=track.drive_label)

        # moving artists, drawn in this order every frame (muscles under the bones)
        self.trail = LineCollection([], linewidths=2.0, capstyle="round", zorder=2)
        self.muscle_lines = LineCollection([], cmap=MUSCLE_CMAP, norm=track.drive_norm,
                                           capstyle="round", zorder=3)
        self.bones, = ax.plot([], [], "-o", color="0.25", lw=5, ms=7, mfc="0.35", zorder=4,
                              solid_capstyle="round")
        self.target_marker, = ax.plot([], [], "*", color="gold", mec="k", ms=17, zorder=5)
        self.hand_marker, = ax.plot([], [], "o", color=HAND_COLOR, mec=HAND_COLOR, ms=10, zorder=6)
        ax.add_collection(self.trail)
        ax.add_collection(self.muscle_lines)
        self.muscle_labels = [ax.text(0, 0, str(i), fontsize=7, ha="center", va="center",
                                      color="0.15", zorder=7, clip_on=True)
                              for i in range(N_MUSCLES)]
        self.time_text = fig.text(0.11, 0.905, "", fontsize=11, fontweight="bold", va="bottom")
        self.phase_text = fig.text(0.11, 0.87, "", fontsize=10, va="bottom")
        self.distance_text = fig.text(0.75, 0.905, "", fontsize=10, ha="right", va="bottom")
        self.moving = [self.trail, self.muscle_lines, self.bones, self.target_marker,
                       self.hand_marker, *self.muscle_labels, self.time_text, self.phase_text,
                       self.distance_text]
        for artist in self.moving:
            artist.set_animated(True)

        # the key sits below the axes, so it never covers the arm
        key = [Line2D([], [], color="0.25", lw=4, marker="o", ms=5, label="arm segments"),
               Line2D([], [], color=MUSCLE_CMAP(0.7), lw=2.5,
                      label={"schematic": "muscles (schematic)"}.get(track.muscle_source,
                                                                     "muscles 0–5")),
               Line2D([], [], ls="", marker="o", color=HAND_COLOR, ms=8, label="hand"),
               Line2D([], [], color=TRAIL_COLOR, lw=2, label=f"hand, last {TRAIL_S:g} s"),
               Line2D([], [], ls="", marker="*", color="gold", mec="k", ms=12,
                      label="target = S_P's hand position")]
        fig.legend(handles=key, loc="lower center", ncol=3, fontsize=8, frameon=False,
                   bbox_to_anchor=(0.47, 0.0))

    # -- frames ---------------------------------------------------------------------------------
    def row_of_frame(self, k: int) -> int:
        """Index into the track of the row frame ``k`` shows."""
        t_frame = self.t_from + k * self.speed / self.fps
        return int(np.clip(np.searchsorted(self.track.t, t_frame + 1e-9, side="right") - 1,
                           0, self.track.t.size - 1))

    def _update(self, row: int) -> None:
        tr = self.track
        first = max(0, row - self.trail_rows)
        trail = tr.hand[first:row + 1]
        if len(trail) >= 2:
            segments = np.stack([trail[:-1], trail[1:]], axis=1)
            fade = np.linspace(0.0, 1.0, len(segments)) ** 1.5   # oldest transparent
            colors = np.tile((*TRAIL_COLOR, 1.0), (len(segments), 1))
            colors[:, 3] = fade
            self.trail.set_segments(segments)
            self.trail.set_color(colors)
        else:
            self.trail.set_segments([])
        muscles = tr.muscles[row]
        drive = tr.drive[row]
        self.muscle_lines.set_segments(muscles)
        self.muscle_lines.set_array(drive)
        self.muscle_lines.set_linewidths(1.5 + 2.5 * np.clip(tr.drive_norm(drive), 0, 1))
        for i, label in enumerate(self.muscle_labels):
            # beside the muscle, 60 % of the way from its proximal end, pushed off the line
            a, b = muscles[i]
            direction = b - a
            normal = np.array([-direction[1], direction[0]]) / max(np.linalg.norm(direction), 1e-9)
            side = 1.0 if SCHEMATIC_POINTS[i][0][2] > 0 else -1.0
            label.set_position(a + 0.6 * direction + side * 0.012 * normal)
        joints = np.array([tr.shoulder, tr.elbow[row], tr.hand[row]])
        self.bones.set_data(joints[:, 0], joints[:, 1])
        target = tr.target[row]
        self.target_marker.set_data([target[0]], [target[1]])
        self.hand_marker.set_data([tr.hand[row, 0]], [tr.hand[row, 1]])
        self.time_text.set_text(f"t = {tr.t[row]:.2f} s")
        self.phase_text.set_text(tr.phase_label[row])
        distance = float(np.linalg.norm(tr.hand[row] - target))
        self.distance_text.set_text(f"distance to target {100 * distance:5.1f} cm"
                                    if np.isfinite(distance) else "no target")

    def frame(self, k: int) -> np.ndarray:
        """Frame ``k`` as an (H, W, 3) uint8 array (a copy)."""
        self._update(self.row_of_frame(k))
        self.canvas.restore_region(self._background)
        for artist in self.moving:
            self.figure.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba())[:, :, :3].copy()

    def frames(self):
        """Every frame, in order."""
        for k in range(self.n_frames):
            yield self.frame(k)

    def data_to_pixel(self, xy) -> np.ndarray:
        """(column, row) of the image pixel showing data point ``xy`` (m): row 0 at the top."""
        x, y = self.axes.transData.transform(np.asarray(xy, dtype=float))
        return np.array([x, self.canvas.get_width_height()[1] - y])


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------
def ffmpeg_executable() -> str | None:
    """The ffmpeg binary imageio-ffmpeg provides (its wheel ships one), or None."""
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:
        return None


def gif_durations_ms(n_frames: int, fps: float) -> list[int]:
    """Per-frame GIF durations (multiples of 10 ms) whose running sum tracks k / fps exactly."""
    edges = np.round(np.arange(n_frames + 1) * 100.0 / fps).astype(int) * 10
    return [max(10, int(d)) for d in np.diff(edges)]


def write_frames(animation: ArmAnimation, out: Path) -> Path:
    """Encode every frame of ``animation`` to ``out`` (.mp4 via ffmpeg, .gif via Pillow).

    An .mp4 asked for without ffmpeg becomes a .gif beside it (logged); returns the path written.
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise AnimationError(f"--out must end in .mp4 or .gif, got {out.name!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    exe = ffmpeg_executable() if suffix == ".mp4" else None
    if suffix == ".mp4" and exe is None:
        out = out.with_suffix(".gif")
        log.warning("no ffmpeg (install imageio-ffmpeg); writing %s instead", out)
        suffix = ".gif"
    if suffix == ".mp4":
        import imageio_ffmpeg

        width, height = animation.canvas.get_width_height()
        writer = imageio_ffmpeg.write_frames(
            str(out), (width, height), fps=animation.fps, codec="libx264", pix_fmt_out="yuv420p",
            quality=7, macro_block_size=16, ffmpeg_log_level="error")
        writer.send(None)   # start ffmpeg
        try:
            for frame in animation.frames():
                writer.send(frame)
        finally:
            writer.close()
        return out
    from PIL import Image

    # an adaptive palette per frame; fast octree: 5 ms a frame against median cut's 30 ms, for a
    # mean error of ~1 level in 255
    images = (Image.fromarray(frame).quantize(colors=255, method=Image.Quantize.FASTOCTREE)
              for frame in animation.frames())
    first = next(images)
    first.save(out, save_all=True, append_images=images, loop=0,
               duration=gif_durations_ms(animation.n_frames, animation.fps), disposal=1)
    return out


@dataclass
class ClipReport:
    """One written clip: where, how long, and what it cost to render."""

    path: Path
    frames: int
    video_s: float
    simulated_s: tuple[float, float]
    wall_s: float

    @property
    def wall_per_video_s(self) -> float:
        return self.wall_s / self.video_s

    def line(self) -> str:
        return (f"{self.path}: {self.frames} frames, {self.video_s:.1f} s of video for "
                f"{self.simulated_s[0]:g}–{self.simulated_s[1]:g} s simulated; rendered in "
                f"{self.wall_s:.1f} s ({self.wall_per_video_s:.2f} s per second of video)")


def animate_run(run, out, *, t_from: float | None = None, t_to: float | None = None,
                speed: float = 1.0, fps: float = FPS, color_by: str = "alpha",
                title: str | None = None) -> ClipReport:
    """Write the animation of ``run`` between ``t_from`` and ``t_to`` (s) to ``out``.

    Defaults: from the start of the first presentation (else the first row), for
    :data:`DEFAULT_WINDOW_S` simulated seconds or to the end of the run.
    """
    if not (speed > 0 and math.isfinite(speed)):
        raise AnimationError(f"--speed must be a positive number, got {speed!r}")
    if not (fps > 0 and math.isfinite(fps)):
        raise AnimationError(f"--fps must be a positive number, got {fps!r}")
    if run.t.size == 0:
        raise AnimationError(f"{run.path or 'the run'} has no recorded rows: nothing to animate")
    first = min([float(run.t[0])] + [p["t_start"] for p in run.presentations[:1]])
    start = first if t_from is None else float(t_from)
    last = float(run.t[-1])
    if t_to is None:   # a window past the end stays empty, so arm_track names the run's span
        stop = min(start + DEFAULT_WINDOW_S, last) if start <= last else start
    else:
        stop = float(t_to)
    if start > stop:
        raise AnimationError(f"--from {start:g} s is after --to {stop:g} s")
    wall = time.perf_counter()
    track = arm_track(run, start, stop, color_by)
    n_frames = frame_count(stop - start, speed, fps)
    if title is None:
        title = (f"config {run.meta.get('config', '?')}, seed {run.meta.get('seed', '?')}"
                 + (f", {speed:g}× real time" if speed != 1 else ", real time"))
    animation = ArmAnimation(track, t_from=start, speed=speed, fps=fps, n_frames=n_frames,
                             title=title)
    path = write_frames(animation, out)
    return ClipReport(path, n_frames, n_frames / fps, (start, stop), time.perf_counter() - wall)


def write_run_clips(run, out_dir, *, first_presentations: int = 2, speed: float = 4.0,
                    fps: float = FPS, video_format: str = "mp4") -> list[ClipReport]:
    """Write the two clips of a results folder and return their reports.

    * ``anim_training_first.<fmt>``: the first ``first_presentations`` training presentations
      (babbling, failed reaches);
    * ``anim_center_out_last.<fmt>``: the last center-out round: the last reach to each distinct
      target, with the holds at the center before them (skilled reaches).

    Both at ``speed`` × real time (default 4: 2 × 40 s of training become 20 s of video). A phase
    the run lacks is skipped with a logged warning.
    """
    out_dir = Path(out_dir)
    reports = []
    training = [p for p in run.presentations if p["phase"] == "train"]
    if training:
        last = training[min(first_presentations, len(training)) - 1]
        reports.append(animate_run(run, out_dir / f"anim_training_first.{video_format}",
                                   t_from=training[0]["t_start"], t_to=last["t_end"],
                                   speed=speed, fps=fps))
    else:
        log.warning("anim_training_first skipped: the run has no training presentations")
    reaches = [k for k, p in enumerate(run.presentations) if p["phase"] == "target"]
    if reaches:
        n_targets = len({run.presentations[k]["target_id"] for k in reaches})
        first = reaches[-n_targets]
        if first > 0 and run.presentations[first - 1]["phase"] == "center":
            first -= 1
        reports.append(animate_run(run, out_dir / f"anim_center_out_last.{video_format}",
                                   t_from=run.presentations[first]["t_start"],
                                   t_to=run.presentations[reaches[-1]]["t_end"],
                                   speed=speed, fps=fps))
    else:
        log.warning("anim_center_out_last skipped: the run has no center-out reaches")
    return reports


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------
def resolve_run_file(results: Path) -> Path:
    """``results/run.h5`` for a results folder, or ``results`` itself when it is a file."""
    results = Path(results)
    if results.is_file():
        return results
    if not results.exists():
        raise FileNotFoundError(f"no results folder {results}")
    path = results / "run.h5"
    if not path.is_file():
        raise FileNotFoundError(f"no run.h5 in {results} (is it a `cosim run` results folder?)")
    return path


def _positive_float(text: str) -> float:
    import argparse

    value = float(text)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def add_animate_parser(subparsers):
    """Add the ``animate`` subcommand to ``cosim``'s subparsers; returns its parser."""
    cmd = subparsers.add_parser("animate", help="draw the arm moving from a run's results file "
                                                "(MP4 via ffmpeg, else GIF)")
    cmd.add_argument("results", help="results folder of `cosim run` (or a run .h5 file)")
    cmd.add_argument("--from", dest="t_from", type=float, default=None, metavar="S",
                     help="first simulated second shown (default: the start of the run)")
    cmd.add_argument("--to", dest="t_to", type=float, default=None, metavar="S",
                     help=f"last simulated second shown (default: --from + {DEFAULT_WINDOW_S:g} s)")
    cmd.add_argument("--speed", type=_positive_float, default=1.0, metavar="X",
                     help="simulated seconds per second of video (default 1: real time)")
    cmd.add_argument("--fps", type=_positive_float, default=FPS, metavar="N",
                     help=f"frames per second of video (default {FPS})")
    cmd.add_argument("--color-by", choices=("alpha", "tension"), default="alpha",
                     help="muscle colour: activation α (default) or tension")
    cmd.add_argument("--out", default=None, metavar="FILE",
                     help="FILE.mp4 or FILE.gif (default RESULTS/animation.mp4; a .gif when "
                          "ffmpeg is missing)")
    cmd.set_defaults(func=main_animate)
    return cmd


def animate_results(results, out=None, *, t_from: float | None = None, t_to: float | None = None,
                    speed: float = 1.0, fps: float = FPS, color_by: str = "alpha") -> ClipReport:
    """What ``cosim animate`` does (and ``cosim.Result.animate``): the clip of a results folder (or a
    run .h5 file) between ``t_from`` and ``t_to`` (s) into ``out`` (default
    ``<folder>/animation.mp4``), the folder locked while it is written; returns its report."""
    path = resolve_run_file(Path(results))
    if t_from is not None and t_to is not None and t_from > t_to:
        raise AnimationError(f"--from {t_from:g} s is after --to {t_to:g} s")
    try:
        run = load_run(path)
    except RunFileError as exc:
        raise AnimationError(str(exc)) from None
    out = Path(out) if out else path.parent / "animation.mp4"
    from ..core.folder_lock import FolderLock

    # one writer per folder: not beside a run that is still writing there, nor another animate
    with FolderLock(out.parent, what="the animation's folder"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # NaN targets between presentations
        return animate_run(run, out, t_from=t_from, t_to=t_to, speed=speed, fps=fps, color_by=color_by)


def main_animate(args) -> int:
    """Run ``cosim animate`` for parsed ``args`` (see :func:`add_animate_parser`)."""
    report = animate_results(args.results, args.out, t_from=args.t_from, t_to=args.t_to, speed=args.speed,
                             fps=args.fps, color_by=args.color_by)
    print(report.line())
    return 0
