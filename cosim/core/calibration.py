"""Calibration of a plant's interface terms from the FMU itself (``cosim calibrate``).

The brain was tuned on one plant, arm6 (``models/arm6.fmu`` with ``models/portmaps/arm6.toml``,
the *reference*): its A units' thresholds and S_A's slopes expect each afferent to move over
arm6's range while the hand moves over the task's workspace. Another arm's spindles move over
other ranges: on arm26 (MotorNet's arm) the biarticular II afferents change 2-3 times as much per
radian as arm6's, the deltoids' half as much (docs/plant_swap.md, "Calibration"). The
calibration measures both plants at rest at the *same joint angles*, the reference's poses with its
hand on the workspace (the protocol's center and its center-out targets), and maps each spindle
afferent (Ia and II) of each muscle affinely so that its range over those poses is the
reference's:

    a_brain = s (a_map) + o,   s = (max_ref - min_ref) / (max_plant - min_plant),  o = min_ref - s min_plant

(a_map: the afferent through the user's map, so a map's own scale and offset are kept and
composed). Joint angles, not hand positions (``Calibration.spindle_poses``; algorithm 4, measured
in docs/plant_swap.md): a spindle senses its muscle's length, a function of the joints, and the
training targets are drawn in joint angles (the protocol's ranges), so the maps must hold over the
training box as they do on arm6; matched at hand positions, a longer arm's center-out ring spans a
smaller elbow range, the maps come out steeper per radian and a muscle's signal ends before the far
training targets. The S_P target patterns are read through the same map, so targets and feedback
stay consistent. The motor inputs get one common factor on their scales (:func:`motor_factor`: the
geometric mean, over muscles and over the workspace's hand positions, each plant at its own pose
for them, of how much less this arm moves per unit α than arm6, the arm's own passive motion left
out; a fixed point, :func:`fixed_point_motor_factor`, because a Hill muscle's response is not
linear in its input; algorithm 5), then per-muscle factors of
geometric mean 1 that balance the joint torques of equal α over the workspace
(:func:`balance_factors`: co-contraction holds the arm still, as it nearly does on arm6). Ib is
left as the map has it, and the report says how the plant responds to co-contraction (the hand's
drift under equal α, :data:`DRIFT_S`), the symptom of a plant that lacks joint impedance, which no
interface term can supply (docs/plant_swap.md).

The calibrated map (a complete port map with a comment block of what was chosen and why) is
cached in the user cache under a key of the FMU's bytes, the map's text, the plant parameters,
the protocol's workspace and :data:`ALGORITHM_VERSION`; ``cosim run --plant X.fmu`` with a map
that carries no ``[calibration]`` for that FMU computes or reads it (:func:`auto_calibrated`).
The reference plant itself is never calibrated: its map is the identity by definition. Its own
measurements, which depend on the workspace only, are made once and cached too
(:func:`reference_measurements`).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..paths import file_sha256
from .portmap import (
    AFFERENT_NAMES,
    DEFAULT_PORT_MAP,
    N_MUSCLES,
    PlantError,
    PortMap,
    Signal,
    load_port_map,
    port_map_toml,
)

ALGORITHM_VERSION = 5
"""Part of the cache key and of ``[calibration]``: bump it when the same inputs would give another map."""

CALIBRATED_AFFERENTS = ("Ia", "II")
"""The afferents whose workspace range is matched to the reference's (Ib is 0 at rest)."""

MIN_RANGE = 1e-9
"""An afferent whose range over the workspace is below this carries no position information."""

ALPHA_PROBE = 0.2
ALPHA_PROBE_S = 0.3
"""The motor probe: one muscle at brain α = ALPHA_PROBE for ALPHA_PROBE_S from rest at each
workspace pose, the others at 0; the joints' displacement |Δq| is the muscle's response per unit α.
Over the workspace, not at the center alone: a muscle's moment arm and force-length operating point
change across the poses (on arm26 the ratio to arm6 goes from 0.85 to 1.42 between the targets), and
the loop has to work at all of them. Measured on arm26, seeds 1-10: the center's factor (1.397,
algorithm 1) left spinal 9/10 and synergistic 7/10 with runaways to 17-29 cm; the workspace's
(1.210) gives 10/10, 2.94 ± 0.34 cm and 7/10, 3.44 ± 0.71 cm (docs/plant_swap.md)."""

MOTOR_TOLERANCE = 0.01
MOTOR_ITERATIONS = 6
"""The motor factor is a fixed point (calibration algorithm 5): the probe is run again through the
map with the factor applied, and the factor multiplied by the new geometric-mean ratio, until that
ratio is within MOTOR_TOLERANCE of 1 (at most MOTOR_ITERATIONS new factors; the ratio reported is
always the last factor's). A plant whose response is
linear in its input (arm6 and its variants) is done after the first pass; arm26's is not: its Hill
muscles' force-velocity curve steepens at low activation (Kistemaker's b_rel falls below a = 0.3),
so a muscle driven harder moves the arm more per unit of input: the first pass (1.349) leaves the
calibrated arm 2 % short of the reference per unit α, the fixed point is 1.379; algorithm 4's single
pass, whose probe also counted the arm's passive motion, left it 13 % short (docs/plant_swap.md)."""

BALANCE_ALPHAS = (0.3, 0.6)
BALANCE_S = 1.0
BALANCE_ITERATIONS = 3
BALANCE_STEP = 0.1
BALANCE_RIDGE = 0.1
"""The torque balance of equal α (:func:`balance_factors`): every muscle at the same brain α
(each of BALANCE_ALPHAS, the tonic co-contraction of the learning configurations: spinal 0.3-0.5,
mixed 0.6-0.7 on arm26 before the balance; 0.2-0.4 with it, and a balance at 0.2 and 0.4 measured no
better, docs/plant_swap.md) for BALANCE_S from rest at each workspace pose; per-muscle factors b_i with
geometric mean 1 are chosen so that the joints stay where they are. Gauss-Newton on log b, a
finite-difference Jacobian of step BALANCE_STEP, a ridge of BALANCE_RIDGE times the mean squared
singular value that picks the smallest change among the many balanced ones (6 muscles, 2 joints).
Why: on arm26 equal α flexes the elbow at a rate that grows with α (at α 0.65: 0.21 rad in 5 s,
arm6 0.02), and configuration 5, whose tonic α is highest, ran into the flexion limit within 30 s
and learned 0/10 (docs/plant_swap.md)."""

DRIFT_ALPHA = 0.3
DRIFT_S = 5.0
DRIFT_WARNING = 3.0
"""The co-contraction probe: every muscle at brain α = DRIFT_ALPHA for DRIFT_S from rest at the
center, through the calibrated map and through it without the torque balance. Measured without
it: arm6 0.8 cm, arm26 1.7 cm, MotorNet's arm26 (no joint impedance) 6.3 cm; with it 0.2 and 0.7 cm.
The report warns when the drift without it is above DRIFT_WARNING times the reference's (at least
0.5 cm): the balance holds the center, but joints without impedance run off once disturbed."""


class CalibrationError(PlantError):
    """The plant cannot be calibrated (the message says why, in one line)."""


@dataclass
class Calibration:
    """What ``calibrate`` chose and measured (``as_dict`` is JSON-ready)."""
    fmu: str
    port_map_source: str
    plant_parameters: dict
    poses: list                      # (q_shoulder, q_elbow) of the plant, one per workspace point
    points: list                     # hand (x, y) of each pose
    afferents: dict                  # "Ia"/"II" -> {"scale": [6], "offset": [6], "plant_range": [[lo, hi]]*6,
                                     #                "reference_range": [[lo, hi]]*6}
    alpha: dict = field(default_factory=dict)   # "factor", "iterations" (the fixed point's factors), "residual",
                                                # "ratios" [P][6] and "plant/reference_response" [P][6][2] of
                                                # the first pass, "balance"
    spindle_poses: list = field(default_factory=list)   # (q1, q2) both plants rest at for the spindle maps:
                                                        # the reference's poses for the workspace points
    drift: dict = field(default_factory=dict)   # plant and reference: hand drift (m) under equal α
    seconds: float = 0.0
    key: str = ""
    cache: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        from .jsonsafe import json_ready

        return json_ready(self.__dict__)


def reference_fmu() -> Path:
    """The reference plant, ``models/arm6.fmu`` (built when missing or stale)."""
    from plant_fmu.build import ensure_fmu

    return ensure_fmu()


def is_reference(fmu_path) -> bool:
    """Whether ``fmu_path`` is the reference plant (same bytes as ``models/arm6.fmu``)."""
    return file_sha256(fmu_path) == file_sha256(reference_fmu())


def workspace_points(protocol) -> list[tuple[float, float]]:
    """The hand positions the ranges are measured at: the protocol's center and its center-out
    targets (paper: (0.3, 0.3) and 8 targets 10 cm around it)."""
    cx, cy = protocol.center
    angles = 2 * np.pi * np.arange(protocol.center_out_targets) / protocol.center_out_targets
    return [(float(cx), float(cy))] + [(float(cx + protocol.center_out_radius * np.cos(a)),
                                        float(cy + protocol.center_out_radius * np.sin(a))) for a in angles]


def _workspace_poses(fmu_path, port_map, parameters, points) -> list[tuple]:
    """The plant's joint angles with the hand at each of ``points`` (its own inverse kinematics)."""
    from .plant import Plant

    with Plant(fmu_path, port_map, parameters=parameters, instance_name="calibration") as plant:
        poses = [plant.inverse_kinematics(*p) for p in points]
    for (x, y), q in zip(points, poses):
        if not np.all(np.isfinite(q)):
            raise CalibrationError(f"{fmu_path}: the workspace point ({x:.3f}, {y:.3f}) m is out of the "
                                   "arm's reach; move the protocol's center or use longer segments")
    return poses


def _rest_rows(fmu_path, port_map, parameters, poses) -> np.ndarray:
    """The afferents (18 per pose, through ``port_map``) at rest at each of ``poses``."""
    from .plant import rest_afferents

    rows = []
    for q in poses:
        try:
            rows.append(rest_afferents(tuple(q), fmu_path, parameters=parameters, port_map=port_map))
        except PlantError as error:
            raise CalibrationError(f"{fmu_path}: cannot rest at the joint angles ({q[0]:.3f}, {q[1]:.3f}) rad "
                                   f"the spindle maps are matched at: {error}") from None
    return np.array(rows)


def _pose(fmu_path, port_map, parameters, hand_xy) -> tuple:
    """The plant's joint angles with the hand at ``hand_xy`` (its own inverse kinematics)."""
    from .plant import Plant

    with Plant(fmu_path, port_map, parameters=parameters, instance_name="probe") as probe:
        return probe.inverse_kinematics(*hand_xy)


def _held(fmu_path, port_map, parameters, pose, drive, seconds: float) -> tuple[dict, dict]:
    """The plant's kinematics (``Plant.kinematics``) at rest at ``pose`` and after ``seconds`` of
    the brain's α held at ``drive`` (6), exchanged every 10 ms: the one probe every measurement
    of this module runs."""
    from .plant import Plant

    with Plant(fmu_path, port_map, start_pose=pose, parameters=parameters, instance_name="probe") as plant:
        before = {k: v.copy() for k, v in plant.kinematics().items()}
        drive = np.asarray(drive, dtype=float)
        for _ in range(int(round(seconds / 0.01))):
            plant.exchange(drive, 0.01)
        return before, {k: v.copy() for k, v in plant.kinematics().items()}


def hand_drift(fmu_path, port_map, parameters, center, *, alpha: float = DRIFT_ALPHA,
               seconds: float = DRIFT_S) -> float:
    """How far (m) the hand moves in ``seconds`` from rest at ``center`` with every muscle at
    brain α = ``alpha`` (see :data:`DRIFT_S`; NaN where the map gives no hand position)."""
    pose = _pose(fmu_path, port_map, parameters, center)
    before, after = _held(fmu_path, port_map, parameters, pose, np.full(N_MUSCLES, float(alpha)), seconds)
    return float(np.linalg.norm(after["hand"] - before["hand"]))


def motor_response(fmu_path, port_map, parameters, pose, *, alpha: float = ALPHA_PROBE,
                   seconds: float = ALPHA_PROBE_S) -> np.ndarray:
    """Δq (rad) of the joints after ``seconds`` of each muscle alone at brain α = ``alpha`` from
    rest at ``pose`` (joint angles), less the Δq with every α at 0 (a pose away from a passive
    spring's rest drifts by itself: arm26 away from (0, π/2)), per unit α, (6, 2) (NaN where the map
    gives no joint angles)."""
    before, after = _held(fmu_path, port_map, parameters, pose, np.zeros(N_MUSCLES), seconds)
    passive = after["q"] - before["q"]
    out = np.full((N_MUSCLES, 2), np.nan)
    for i in range(N_MUSCLES):
        before, after = _held(fmu_path, port_map, parameters, pose, alpha * np.eye(N_MUSCLES)[i], seconds)
        out[i] = (after["q"] - before["q"] - passive) / alpha
    return out


def equal_alpha_drift(fmu_path, port_map, parameters, poses) -> np.ndarray:
    """Δq (rad) of the joints after :data:`BALANCE_S` with every muscle at the same brain α, from
    rest at each of ``poses`` (joint angles), for each of :data:`BALANCE_ALPHAS`: (P, A, 2)."""
    out = np.full((len(poses), len(BALANCE_ALPHAS), 2), np.nan)
    for k, pose in enumerate(poses):
        for j, alpha in enumerate(BALANCE_ALPHAS):
            before, after = _held(fmu_path, port_map, parameters, pose, np.full(N_MUSCLES, float(alpha)), BALANCE_S)
            out[k, j] = after["q"] - before["q"]
    return out


def balance_factors(fmu_path, port_map: PortMap, parameters, poses) -> dict:
    """Per-muscle factors b (geometric mean 1) on the motor inputs' scales that make equal α hold
    the joints still over the workspace (:data:`BALANCE_ALPHAS`). Returns ``factors`` (6),
    ``drift_before``/``drift_after`` (rad, the (P, A, 2) responses of :func:`equal_alpha_drift`).

    The calibration applies b_plant / b_reference: the reference is not balanced either (arm6's
    b = 0.96-1.04), and the brain was tuned with its small bias, so a plant is balanced as far as
    the reference is, and the reference seen through its own map is left as it is."""
    from .portmap import with_alpha_scale

    def drift(log_b):
        return equal_alpha_drift(fmu_path, with_alpha_scale(port_map, np.exp(log_b)), parameters, poses).ravel()

    keep_mean = np.eye(N_MUSCLES) - 1.0 / N_MUSCLES      # steps that leave the geometric mean alone
    log_b = np.zeros(N_MUSCLES)
    before = current = drift(log_b)
    for _ in range(BALANCE_ITERATIONS):
        jacobian = np.stack([(drift(log_b + BALANCE_STEP * e) - current) / BALANCE_STEP
                             for e in np.eye(N_MUSCLES)], axis=1) @ keep_mean
        ridge = BALANCE_RIDGE * np.trace(jacobian.T @ jacobian) / N_MUSCLES
        step = keep_mean @ np.linalg.solve(jacobian.T @ jacobian + ridge * np.eye(N_MUSCLES),
                                           -jacobian.T @ current - ridge * log_b)
        trial = drift(log_b + step)
        if not np.linalg.norm(trial) < np.linalg.norm(current):
            break                                         # no better: keep the last balanced factors
        log_b, current = log_b + step, trial
    shape = (len(poses), len(BALANCE_ALPHAS), 2)       # equal_alpha_drift's, raveled for the algebra
    return {"factors": np.exp(log_b).tolist(), "alphas": list(BALANCE_ALPHAS), "seconds": BALANCE_S,
            "drift_before": before.reshape(shape).tolist(), "drift_after": current.reshape(shape).tolist()}


def reference_measurements(points, center) -> dict:
    """The reference plant's side of a calibration over the workspace ``points`` (hand positions)
    and the protocol's ``center``: ``poses`` (:func:`_workspace_poses`) and ``rest`` afferents there
    (:func:`_rest_rows`),
    ``response`` (:func:`motor_response` per pose), ``balance`` (its own :func:`balance_factors`)
    and ``drift`` (:func:`hand_drift`). Nothing of the plant being calibrated enters them, so they
    are measured once and kept in the user cache (``calibration/reference-<key>.json``, keyed on
    the reference FMU's bytes, the points, the center, the probes' constants and
    :data:`ALGORITHM_VERSION`); a damaged entry is measured again."""
    ref = reference_fmu()
    payload = {"fmu": file_sha256(ref), "points": [[float(x) for x in p] for p in points],
               "center": [float(x) for x in center], "version": ALGORITHM_VERSION,
               "probes": [ALPHA_PROBE, ALPHA_PROBE_S, list(BALANCE_ALPHAS), BALANCE_S, BALANCE_ITERATIONS,
                          BALANCE_STEP, BALANCE_RIDGE, DRIFT_ALPHA, DRIFT_S]}
    key = hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()
    path = cache_dir() / f"reference-{key[:32]}.json"
    try:
        stored = json.loads(path.read_text())
        return {"poses": [tuple(q) for q in stored["poses"]], "rest": np.array(stored["rest"]),
                "response": np.array(stored["response"]), "balance": stored["balance"],
                "drift": float(stored["drift"])}
    except (OSError, ValueError, KeyError, TypeError):
        pass                    # not measured yet, or damaged: measured again and rewritten
    poses = _workspace_poses(ref, DEFAULT_PORT_MAP, {}, points)
    rest = _rest_rows(ref, DEFAULT_PORT_MAP, {}, poses)
    measured = {"poses": [tuple(float(x) for x in q) for q in poses], "rest": rest,
                "response": np.array([motor_response(ref, DEFAULT_PORT_MAP, {}, q) for q in poses]),
                "balance": balance_factors(ref, load_port_map(DEFAULT_PORT_MAP, ref), {}, poses),
                "drift": hand_drift(ref, DEFAULT_PORT_MAP, {}, center)}
    from .jsonsafe import json_ready

    _write_atomic(path, json.dumps(json_ready(measured)))
    return measured


def motor_factor(plant_response: np.ndarray, reference_response: np.ndarray) -> tuple[float, np.ndarray]:
    """The factor c on every motor input's scale, and the ratios r_p,i it comes from:
    r_p,i = |R_ref,p,i| / |R_p,i| (how much less muscle i moves this arm per unit α from pose p than
    the reference's muscle i moves arm6 from the same hand position), c = their geometric mean over
    muscles and poses; responses are (P, 6, 2) (or (6, 2), one pose). One common factor, not r_i
    each: it matches the loop's motor authority while keeping the map's balance of flexors and
    extensors (per-muscle factors measured from rest change the torque of equal α: on arm26 the
    hand then drifts 4 cm in 2 s of co-contraction instead of 0.5 cm, docs/plant_swap.md)."""
    ratios = np.linalg.norm(reference_response, axis=-1) / np.linalg.norm(plant_response, axis=-1)
    return float(np.exp(np.mean(np.log(ratios)))), ratios


def _within_tolerance(ratio: float) -> bool:
    """Whether a motor ratio reference / plant is within :data:`MOTOR_TOLERANCE` of 1."""
    return abs(math.log(ratio)) <= MOTOR_TOLERANCE


def fixed_point_motor_factor(fmu_path, port_map: PortMap, calibration: Calibration, parameters, poses,
                             reference_response: np.ndarray, factor: float) -> tuple[list[float], float]:
    """The motor factors of the fixed-point iteration (:data:`MOTOR_TOLERANCE`) from the first
    pass's ``factor``, the last one being the calibration's, and the geometric-mean ratio
    reference / plant left through the map with it (within the tolerance of 1 unless the
    iterations ran out). ``calibration`` carries the afferent maps (the probe reads joint angles
    only; they are applied so that the map is the one the brain will see)."""
    factors = [float(factor)]
    for repeat in range(MOTOR_ITERATIONS + 1):
        scaled = apply(port_map, dataclasses.replace(calibration, alpha={"factor": factors[-1]}))
        response = np.array([motor_response(fmu_path, scaled, parameters, q) for q in poses])
        residual, _ = motor_factor(response, reference_response)    # of the last factor, always
        if _within_tolerance(residual) or repeat == MOTOR_ITERATIONS:
            break
        factors.append(factors[-1] * residual)
    return factors, float(residual)


def calibrate(fmu_path, port_map=None, plant_parameters=None, protocol=None) -> Calibration:
    """The interface terms of ``fmu_path`` (through ``port_map``) against the reference plant
    (module docstring); raises :class:`CalibrationError` naming the afferent that cannot be mapped."""
    from .protocols import load_protocol

    started = time.perf_counter()
    protocol = protocol or load_protocol()
    parameters = dict(plant_parameters or {})
    pm = load_port_map(port_map, fmu_path)
    points = workspace_points(protocol)
    poses = _workspace_poses(fmu_path, pm, parameters, points)
    ref = reference_measurements(points, protocol.center)
    ref_rows = ref["rest"]
    # the spindles at the reference's joint angles, not at this arm's poses for the same hand positions:
    # a muscle's length is a function of the joints, and the training targets are drawn in joint angles
    plant_rows = _rest_rows(fmu_path, pm, parameters, ref["poses"])
    afferents = {}
    for kind in CALIBRATED_AFFERENTS:
        cols = [AFFERENT_NAMES.index(f"{kind}_{i}") for i in range(N_MUSCLES)]
        lo, hi = plant_rows[:, cols].min(0), plant_rows[:, cols].max(0)
        ref_lo, ref_hi = ref_rows[:, cols].min(0), ref_rows[:, cols].max(0)
        for i in range(N_MUSCLES):
            if not hi[i] - lo[i] > MIN_RANGE:
                raise CalibrationError(
                    f"{fmu_path}: afferent {kind}_{i} ({pm.afferents[cols[i]].variable}) does not change over "
                    f"the workspace ({lo[i]:.4g} at every pose); check the port map's {kind} entry")
        scale = (ref_hi - ref_lo) / (hi - lo)
        offset = ref_lo - scale * lo
        afferents[kind] = {"scale": scale.tolist(), "offset": offset.tolist(),
                           "plant_range": np.stack([lo, hi], 1).tolist(),
                           "reference_range": np.stack([ref_lo, ref_hi], 1).tolist()}
    calibration = Calibration(fmu=str(fmu_path), port_map_source=pm.source, plant_parameters=parameters,
                              poses=[list(map(float, q)) for q in poses], points=[list(p) for p in points],
                              afferents=afferents, spindle_poses=[list(map(float, q)) for q in ref["poses"]])
    unbalanced = None        # the map with the motor factor and without the torque balance
    if pm.kinematics and {"q_shoulder", "q_elbow"} <= {sig.name for sig in pm.kinematics}:
        plant_response = np.array([motor_response(fmu_path, pm, parameters, q) for q in poses])
        reference_response = ref["response"]
        size = np.linalg.norm(plant_response, axis=-1)
        if not np.all(size > 1e-9):
            k, i = np.unravel_index(int(np.argmin(size)), size.shape)
            raise CalibrationError(f"{fmu_path}: muscle {i} ({pm.inputs[i].variable}) does not move the arm "
                                   f"(|dq| = {size[k, i] * ALPHA_PROBE:.3g} rad after {ALPHA_PROBE_S:g} s at alpha "
                                   f"{ALPHA_PROBE:g} from the hand at ({points[k][0]:.3f}, {points[k][1]:.3f}) m); "
                                   "check the port map's inputs")
        factor, ratios = motor_factor(plant_response, reference_response)
        factors, residual = fixed_point_motor_factor(fmu_path, pm, calibration, parameters, poses,
                                                     reference_response, factor)
        calibration.alpha = {"factor": factors[-1], "ratios": ratios.tolist(), "iterations": factors,
                             "residual": residual, "plant_response": plant_response.tolist(),
                             "reference_response": reference_response.tolist()}
        unbalanced = apply(pm, calibration)
        balance = balance_factors(fmu_path, unbalanced, parameters, poses)
        reference = ref["balance"]
        calibration.alpha["balance"] = {
            **balance, "plant_factors": balance["factors"], "reference_factors": reference["factors"],
            "factors": (np.asarray(balance["factors"]) / np.asarray(reference["factors"])).tolist()}
    calibrated = apply(pm, calibration)
    plant_m = hand_drift(fmu_path, calibrated, parameters, protocol.center)
    calibration.drift = {
        "alpha": DRIFT_ALPHA, "seconds": DRIFT_S, "plant_m": plant_m,
        "unbalanced_m": plant_m if unbalanced is None else hand_drift(fmu_path, unbalanced, parameters,
                                                                       protocol.center),
        "reference_m": ref["drift"]}
    calibration.seconds = time.perf_counter() - started
    return calibration


def apply(port_map: PortMap, calibration: Calibration) -> PortMap:
    """``port_map`` with the calibration's afferent maps composed onto its own scales and offsets,
    and its motor factor and torque balance (once computed) onto the inputs'."""
    afferents = []
    for signal in port_map.afferents:
        kind, _, index = signal.name.partition("_")
        if kind in calibration.afferents:
            s = calibration.afferents[kind]["scale"][int(index)]
            o = calibration.afferents[kind]["offset"][int(index)]
            signal = Signal(signal.name, signal.variable, s * signal.scale, s * signal.offset + o, signal.where)
        afferents.append(signal)
    inputs = port_map.inputs
    if calibration.alpha:
        from .portmap import with_alpha_scale

        factors = np.full(N_MUSCLES, calibration.alpha["factor"])
        if "balance" in calibration.alpha:
            factors = factors * np.asarray(calibration.alpha["balance"]["factors"])
        inputs = with_alpha_scale(port_map, factors).inputs
    return PortMap(**{**port_map.__dict__, "afferents": tuple(afferents), "inputs": inputs})


def _fmt(values, digits: int = 4) -> str:
    return ", ".join(f"{v:.{digits}f}" for v in values)


def report_lines(calibration: Calibration) -> list[str]:
    """The short report ``cosim calibrate`` prints and the calibrated map's comment block holds."""
    lines = [f"calibration of {calibration.fmu} (port map {calibration.port_map_source}) against the "
             f"reference plant arm6, algorithm {ALGORITHM_VERSION}",
             "plant parameters: " + (json.dumps(calibration.plant_parameters) if calibration.plant_parameters
                                     else "defaults"),
             f"workspace: {len(calibration.points)} hand positions (protocol center and center-out targets)",
             "spindle afferents, per muscle 0..5: range at rest over the reference's joint angles for those "
             "positions (both plants at the same angles), plant -> reference, and the affine map s a + o that "
             "matches them:"]
    for kind, entry in calibration.afferents.items():
        plant = " ".join(f"[{lo:.3f},{hi:.3f}]" for lo, hi in entry["plant_range"])
        ref = " ".join(f"[{lo:.3f},{hi:.3f}]" for lo, hi in entry["reference_range"])
        lines += [f"  {kind} plant     {plant}", f"  {kind} reference {ref}",
                  f"  {kind} scale s = {_fmt(entry['scale'])}", f"  {kind} offset o = {_fmt(entry['offset'])}"]
    if calibration.alpha:
        a = calibration.alpha
        plant, ref = np.asarray(a["plant_response"]), np.asarray(a["reference_response"])
        ratios = np.asarray(a["ratios"])
        lines += [f"motor inputs: joint displacement |dq| per unit alpha (rad) after {ALPHA_PROBE_S:g} s of one muscle "
                  f"at alpha {ALPHA_PROBE:g} from rest, per muscle 0..5, plant -> reference:",
                  f"  at the center: plant     {_fmt(np.linalg.norm(plant[0], axis=-1))}",
                  f"  at the center: reference {_fmt(np.linalg.norm(ref[0], axis=-1))}",
                  f"  ratio reference / plant, geometric mean over the workspace, per muscle: "
                  f"{_fmt(np.exp(np.log(ratios).mean(0)))}",
                  f"  the same, per workspace position (muscles pooled): {_fmt(np.exp(np.log(ratios).mean(1)))}",
                  f"  first pass: factor on every input scale (geometric mean over muscles and workspace) "
                  f"{a['iterations'][0]:.4f}",
                  f"  fixed point (the probe repeated through the map until the ratio is within "
                  f"{100 * MOTOR_TOLERANCE:g} % of 1; the response need not be linear in alpha): "
                  f"{' -> '.join(f'{f:.4f}' for f in a['iterations'])}, ratio left {a['residual']:.4f}"
                  + ("" if _within_tolerance(a["residual"]) else
                     f" (not within it after {len(a['iterations']) - 1} repeat"
                     f"{'' if len(a['iterations']) == 2 else 's'})"),
                  f"  factor on every input scale: {a['factor']:.4f}"]
        if "balance" in a:
            b = a["balance"]
            before, after = (np.abs(np.asarray(b[k])).max(axis=0) for k in ("drift_before", "drift_after"))
            levels = ", ".join(f"{x:g}" for x in b["alphas"])
            lines += [f"torque balance: every muscle at the same alpha ({levels}) for {b['seconds']:g} s from rest at "
                      "each workspace position; per-muscle factors (geometric mean 1) that hold the joints still:",
                      f"  plant b = {_fmt(b['plant_factors'])}; reference b = {_fmt(b['reference_factors'])}",
                      f"  balance factors b_plant / b_reference on the input scales = {_fmt(b['factors'])}",
                      "  largest |dq| (rad) over the workspace, shoulder and elbow, per alpha, plant with b_plant: "
                      f"before {'; '.join(_fmt(r, 3) for r in before)} -> after {'; '.join(_fmt(r, 3) for r in after)}"]
    else:
        lines.append("motor inputs: as the map has them (the map gives no joint angles to measure the response)")
    drift = calibration.drift
    if drift:
        lines.append(f"co-contraction probe (every muscle at alpha {drift['alpha']} for {drift['seconds']:g} s from "
                     f"rest at the center): the hand moves {100 * drift['plant_m']:.1f} cm, "
                     f"{100 * drift['unbalanced_m']:.1f} cm without the torque balance "
                     f"(reference {100 * drift['reference_m']:.1f} cm)")
        if drift["unbalanced_m"] > DRIFT_WARNING * max(drift["reference_m"], 0.005):
            lines.append("  warning: the plant drifts under co-contraction much faster than the reference: it "
                         "likely lacks joint impedance, which no interface term supplies (docs/plant_swap.md)")
    lines.append(f"calibrated in {calibration.seconds:.1f} s")
    return lines


def calibrated_map_text(port_map: PortMap, calibration: Calibration, fmu_sha256: str) -> str:
    """The complete calibrated port map, the report as its comment block."""
    header = "\n".join(["Port map calibrated by `cosim calibrate` (cosim.core.calibration); what it chose and why:",
                        *report_lines(calibration),
                        "Ia and II below are the original map's entries with the affine maps composed onto them."])
    chosen = {}
    if calibration.alpha:       # what it chose, for summary.json and `cosim sweep`'s table
        chosen["motor_factor"] = float(calibration.alpha["factor"])
        if "balance" in calibration.alpha:
            chosen["balance_factors"] = [float(b) for b in calibration.alpha["balance"]["factors"]]
    return port_map_toml(apply(port_map, calibration), header=header, calibration={
        "version": ALGORITHM_VERSION, "fmu_sha256": fmu_sha256,
        "plant_parameters": dict(calibration.plant_parameters), "key": calibration.key, **chosen,
        "seconds": round(float(calibration.seconds), 1)})


def cache_key(fmu_path, port_map: PortMap, port_map_text: str, plant_parameters: dict, protocol) -> str:
    payload = json.dumps({
        "fmu": file_sha256(fmu_path), "port_map": port_map_text,
        "plant_parameters": {k: plant_parameters[k] for k in sorted(plant_parameters)},
        "workspace": workspace_points(protocol), "reference": file_sha256(reference_fmu()),
        "version": ALGORITHM_VERSION}, sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()


def cache_dir() -> Path:
    """``calibration/`` in the user cache (``cosim.paths.cache_dir``)."""
    from ..paths import cache_dir as user_cache

    return user_cache() / "calibration"


def _map_text(port_map: PortMap) -> str:
    path = Path(port_map.source)
    return path.read_text() if path.is_file() else port_map_toml(port_map)


def needs_calibration(fmu_path, port_map: PortMap, plant_parameters: dict) -> bool:
    """False for the reference plant and for a map whose ``[calibration]`` was computed for this
    FMU's bytes and these plant parameters; True otherwise."""
    from plant_fmu.build import resolve_fmu_path

    fmu_path = resolve_fmu_path(fmu_path)
    cal = dict(port_map.calibration)
    if cal:
        return not (cal.get("fmu_sha256") == file_sha256(fmu_path)
                    and dict(cal.get("plant_parameters", ())) == dict(plant_parameters))
    # the reference plant as built is the brain's own; with other parameters it is another arm
    return bool(plant_parameters) or not is_reference(fmu_path)


def calibrate_to_file(fmu_path, port_map=None, plant_parameters=None, protocol=None, *, out=None,
                      use_cache: bool = True) -> tuple[Path, Calibration | None]:
    """The calibrated map's path (``out``, else the cache's file) and the calibration (None when it
    was read from the cache). Writes atomically; an existing ``out`` is the caller's to refuse."""
    from plant_fmu.build import resolve_fmu_path

    from .protocols import load_protocol

    fmu_path = resolve_fmu_path(fmu_path)
    protocol = protocol or load_protocol()
    parameters = dict(plant_parameters or {})
    pm = load_port_map(port_map, fmu_path)
    parameters = {**dict(pm.parameters), **parameters}
    text = _map_text(pm)
    key = cache_key(fmu_path, pm, text, parameters, protocol)
    cached = cache_dir() / f"{key[:32]}.toml"
    if use_cache and out is None and cached.is_file():
        return cached, None
    # in a watched child process: a plant that crashes or hangs in the probes gives one line
    # (cosim.core.plant_watch), not the end of the process that asked
    from .plant_watch import supervised

    calibration = supervised(lambda: calibrate(fmu_path, pm, parameters, protocol), fmu=str(fmu_path))
    calibration.key = key
    result = calibrated_map_text(pm, calibration, file_sha256(fmu_path))
    target = Path(out) if out is not None else cached
    _write_atomic(target, result)
    if out is not None and use_cache:
        _write_atomic(cached, result)
    return target, calibration


def map_with_parameters(fmu_path, port_map, parameters: dict) -> Path:
    """A port-map file: ``port_map`` (for ``fmu_path``) with ``parameters`` (text or numbers,
    checked against the FMU and converted, ``cosim.core.plant_parameters``) joined to its
    ``[parameters]``, the caller's winning; written once per content in the user cache
    (``portmaps/``), so worker processes open the plant with the same values."""
    from fmpy import read_model_description

    from plant_fmu.build import resolve_fmu_path

    from .plant_parameters import check_parameters

    fmu_path = resolve_fmu_path(fmu_path)
    if not fmu_path.is_file():
        raise PlantError(f"no FMU at {fmu_path}; build it with `cosim build-fmu` or check the path")
    from .portmap import validate_plant

    validate_plant(fmu_path, port_map)  # a file that is no FMU: one line, before its parameters are read
    pm = load_port_map(port_map, fmu_path)
    checked = check_parameters(parameters, read_model_description(str(fmu_path)), fmu_path,
                               where="--plant-param: ")
    merged = PortMap(**{**pm.__dict__, "parameters": tuple({**dict(pm.parameters), **checked}.items())})
    header = (f"Port map {pm.source} with the plant parameters given on the command line "
              f"(--plant-param) joined to its [parameters]; written by cosim.core.calibration.map_with_parameters")
    text = port_map_toml(merged, header=header, calibration=calibration_table(pm))
    target = cache_dir().parent / "portmaps" / f"{hashlib.sha256(text.encode()).hexdigest()[:32]}.toml"
    if not target.is_file():
        _write_atomic(target, text)
    return target


def calibration_table(port_map: PortMap) -> dict:
    """A map's ``[calibration]`` as a plain dict (its nested plant parameters a dict again)."""
    return {k: dict(v) if k == "plant_parameters" else list(v) if isinstance(v, tuple) else v
            for k, v in port_map.calibration}


def _write_atomic(target: Path, text: str) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w") as stream:
            stream.write(text)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def auto_calibrated(fmu_path, port_map=None, plant_parameters=None, protocol=None, *, report=None):
    """The port map a run should use: ``port_map`` itself when it needs no calibration
    (:func:`needs_calibration`), else the cached or freshly computed calibrated map's path.
    ``report`` (a callable taking one line) is told which, in one line."""
    from plant_fmu.build import resolve_fmu_path

    if fmu_path is None:
        return port_map
    fmu_path = resolve_fmu_path(fmu_path)
    pm = load_port_map(port_map, fmu_path)
    parameters = {**dict(pm.parameters), **dict(plant_parameters or {})}
    if not needs_calibration(fmu_path, pm, parameters):
        return port_map
    path, calibration = calibrate_to_file(fmu_path, pm, parameters, protocol)
    if report is not None:
        how = f"computed in {calibration.seconds:.1f} s" if calibration is not None else "read from the cache"
        report(f"calibrated the interface of {fmu_path} to the brain's reference plant ({how}): {path} "
               f"(`cosim calibrate` for the report)")
    return str(path)
