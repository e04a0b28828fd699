"""The one table of FMU variables of our plants.

Both ``modelDescription.xml`` and the C value-reference header (``arm6_variables.h`` with its tables
in ``arm6_variables.c``) are generated from the variant's table at build time, so they cannot
drift. :data:`VARIABLES` is arm6's table. :data:`VARIANTS` are the plants built from these C
sources: ``arm6_alt`` is arm6's muscle model and variables with other start values (segment
lengths, masses, muscle gains); ``arm26`` is another muscle model (:data:`MUSCLE_MODELS`: MotorNet's
RigidTendonArm26, its numbers and sources below) with arm6's inputs and outputs under the same
names. Every generator takes the variant's name.
arm6's parameter values follow ``model-notes.md`` sections 1 and 2 where they differ from the
paper's appendix table (the muscle gains g, g_Ia and g_II).
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace
from xml.sax.saxutils import quoteattr

MODEL_IDENTIFIER = "arm6"
MODEL_NAME = "arm6"
N_MUSCLES = 6
MUSCLE_NAMES = (
    "biarticular biceps",
    "anterior deltoid",
    "posterior deltoid",
    "biarticular triceps",
    "brachialis",
    "monoarticular triceps",
)
#: Reference pose q = (0, pi/2): hand at (0.3, 0.3); rest lengths l0 are taken here (notes 1.2, 2.1).
REFERENCE_POSE = (0.0, math.pi / 2)

# Insertion points in the reference pose (notes 1.2): ((x, y) proximal, (x, y) distal).
_INSERTION_POINTS = (
    ((-0.01, 0.04), (0.29, 0.03)),
    ((0.00, 0.05), (0.10, 0.04)),
    ((0.01, -0.05), (0.11, -0.04)),
    ((0.00, -0.04), (0.30, -0.03)),
    ((0.20, 0.02), (0.29, 0.03)),
    ((0.20, -0.02), (0.30, -0.03)),
)
#: Segment each insertion point is fixed to (notes 1.2); generated into the C tables as well.
PROXIMAL_SEGMENTS = ("trunk", "trunk", "trunk", "trunk", "upper arm", "upper arm")
DISTAL_SEGMENTS = ("forearm", "upper arm", "upper arm", "forearm", "forearm", "forearm")
_SEGMENT_ENUM = {"trunk": "ARM6_SEGMENT_TRUNK", "upper arm": "ARM6_SEGMENT_UPPER", "forearm": "ARM6_SEGMENT_FORE"}

_MUSCLE_GAIN = (67.11, 75.0, 75.0, 67.11, 75.0, 75.0)  # notes 2.1 (paper's 0.75 N is a misprint)
_G_IA = (7.5, 25.0, 25.0, 7.5, 27.5, 27.5)  # notes 2.3
_G_II = (14.92, 16.0, 16.0, 14.92, 16.0, 16.0)  # notes 2.3
_ARM6_K_SE, _ARM6_K_PE = 20.0, 20.0  # eq:hill1's elasticities, notes 2.1

CAUSALITIES = ("input", "output", "parameter", "calculatedParameter")
TYPES = ("Real", "Integer", "Boolean")
CONSTRAINTS = ("none", "positive", "nonnegative")


@dataclass(frozen=True)
class Variable:
    """One FMU variable.

    ``constraint`` is checked by the FMU whenever the variable is set ("positive" or
    "nonnegative"; every Real must also be finite). ``vr`` is assigned per type in table order.
    """

    name: str
    type: str
    causality: str
    description: str
    unit: str | None = None
    start: float | int | bool | None = None
    tunable: bool = False
    constraint: str = "none"
    vr: int = -1

    @property
    def variability(self) -> str:
        if self.causality in ("input", "output"):
            return "continuous" if self.type == "Real" else "discrete"
        return "tunable" if self.tunable else "fixed"

    @property
    def initial(self) -> str | None:
        if self.causality == "parameter":
            return "exact"
        if self.causality in ("output", "calculatedParameter"):
            return "calculated"
        return None

    @property
    def c_name(self) -> str:
        return "ARM6_VR_" + self.name.upper()


def _per_muscle(name: str, description: str, **kwargs) -> list[Variable]:
    starts = kwargs.pop("starts", None)
    out = []
    for i in range(N_MUSCLES):
        if starts is not None:
            kwargs["start"] = starts[i]
        out.append(
            Variable(f"{name}_{i}", description=f"{description} of muscle {i} ({MUSCLE_NAMES[i]})", **kwargs)
        )
    return out


def _real_param(name, start, unit, description, constraint="none", tunable=False) -> Variable:
    return Variable(name, "Real", "parameter", description, unit, start, tunable, constraint)


def _outputs(name: str, unit: str | None, description: str) -> list[Variable]:
    return _per_muscle(name, description, type="Real", causality="output", unit=unit)


#: Muscle (and body) models the C sources implement; each names the plant-specific C files the build
#: links besides the common ones (``model.c``, ``muscles.c``, ``arm_dynamics.c``, ``dopri5.c``,
#: ``fmi2_arm6.c``). ``viscoelastic``: arm6's linear Hill muscles between insertion points on
#: uniform rods (notes 1-2). ``hill_rigid_tendon``: arm26's Hill muscles with force-length and
#: force-velocity curves, rigid tendons, polynomial moment arms and rigid bodies with centres of mass.
MUSCLE_MODELS: dict[str, tuple[str, ...]] = {
    "viscoelastic": ("arm_geometry.c", "plant_arm6.c"),
    "hill_rigid_tendon": ("arm26_geometry.c", "plant_arm26.c"),
}


# --- arm26: the two-joint, six-muscle arm of MotorNet's RigidTendonArm26 ---------------------------
# Numbers only are taken from these sources; the equations are our own C (plant_arm26.c,
# arm26_geometry.c) and are given in docs/plant_swap.md.
#   [MN-E] MotorNet (Codol et al., eLife 2024), motornet/effector.py, class RigidTendonArm26: the
#          skeleton, joint limits, and per muscle F_max, optimal fibre length, tendon length and the
#          moment-arm polynomial coefficients a0..a3.
#   [MN-M] MotorNet, motornet/muscle.py: RigidTendonHillMuscle (force-length, passive and
#          force-velocity constants) and Muscle.activation_ode (activation time constants).
#   [NK00] Nijhof & Kouwenhoven (2000), Simulation of multijoint arm movements, in Winters & Crago
#          (eds.), Biomechanics and Neural Control of Posture and Movement, 363-372: cited by [MN-E]
#          for the skeleton and the lumped six-muscle geometry.
#   [K10]  Kistemaker, Wong & Gribble (2010), J Neurophysiol 104:2985-2994: cited by [MN-M] for the
#          Hill muscle; its velocities are in optimal fibre lengths per second.
#   [LT04] Li & Todorov (2004), ICINCO: the planar two-joint, six-muscle arm layout (shoulder flexor
#          and extensor, elbow flexor and extensor, biarticular flexor and extensor).
#   [T03]  Thelen (2003), J Biomech Eng 125:70-77: activation dynamics, cited by [MN-M].
@dataclass(frozen=True)
class Arm26Muscle:
    """One arm26 muscle in brain order, with MotorNet's name and numbers ([MN-E]).

    Musculotendon length l_MT(q) = a0 + sum_j (a1_j + a2_j (q_j - a3_j)) (q_j - a3_j), with
    a3 = (pi/2, 0); so dl_MT/dq_j = a1_j + 2 a2_j (q_j - a3_j) and our moment arm is its negative.
    """

    motornet_name: str
    max_isometric_force: float  # N
    optimal_fibre_length: float  # m
    tendon_slack_length: float  # m
    length_a0: float  # m
    length_a1_shoulder: float  # m/rad
    length_a1_elbow: float  # m/rad
    length_a2_elbow: float  # m/rad^2
    length_a2_shoulder: float = 0.0  # m/rad^2 (0 for every muscle in [MN-E])


#: arm26's muscles in the brain's order (MUSCLE_NAMES); MotorNet's order is pectoralis, deltoid,
#: brachioradialis, tricepslat, biceps, tricepslong.
ARM26_MUSCLES = (
    Arm26Muscle("biceps", 414.0, 0.137, 0.204, 0.3329, -0.03, -0.016, -5.7e-3),
    Arm26Muscle("pectoralis", 838.0, 0.134, 0.039, 0.151, -0.03, 0.0, 0.0),
    Arm26Muscle("deltoid", 1207.0, 0.140, 0.066, 0.2322, 0.03, 0.0, 0.0),
    Arm26Muscle("tricepslong", 603.0, 0.127, 0.217, 0.2989, 0.03, 0.03, -3.2e-3),
    Arm26Muscle("brachioradialis", 1422.0, 0.092, 0.172, 0.2859, 0.0, -0.014, -4e-3),
    Arm26Muscle("tricepslat", 1549.0, 0.093, 0.187, 0.2355, 0.0, 0.025, -2.2e-3),
)
#: Active force-length parabola's width and floor ([MN-M]).
_ARM26_FL_WIDTH, _ARM26_FL_MIN = 0.66, 0.01
#: Angle offsets a3 of the moment-arm polynomials ([MN-E]).
ARM26_LENGTH_Q_OFFSET = (math.pi / 2, 0.0)
#: Skeleton ([MN-E], from [NK00]): lengths, masses, centre-of-mass distances from the proximal
#: joint, inertias about the centre of mass.
ARM26_SEGMENTS = dict(L_upper=0.309, L_fore=0.333, m_upper=1.82, m_fore=1.43, com_upper=0.135,
                      com_fore=0.165, inertia_upper=0.051, inertia_fore=0.057)
#: Joint limits [rad]. [MN-E] uses shoulder [0, 135 deg] and elbow [0, 155 deg]; its comment says the
#: shoulder range "used to be -90 180". A lower shoulder limit of 0 would exclude the protocol's
#: workspace (center-out targets need q1 down to about -0.45 rad, training draws q1 >= -0.09), so
#: arm26 keeps MotorNet's earlier -90 deg lower shoulder limit and its current upper limits.
ARM26_JOINT_LIMITS = dict(q_shoulder_min=-math.pi / 2, q_shoulder_max=math.radians(135.0),
                          q_elbow_min=0.0, q_elbow_max=math.radians(155.0))

#: Passive joint impedance of arm26, which MotorNet's arm does not have (``passive_joints`` false
#: turns it off; docs/plant_swap.md, "Passive joints", has the measurements behind the values):
#: viscous friction 3 N m s/rad per joint, the paper's "moderate viscous friction" of arm6 (the plant
#: the brain was tuned on; about ten times human passive viscosity, 0.2-1 N m s/rad in Katayama &
#: Kawato 1993 and MyoSuite), and a spring of 0.5 N m/rad per joint about MotorNet's reference pose
#: (0, pi/2), enough to outweigh the elbow's negative muscle stiffness under co-contraction (-0.12
#: to -0.28 N m/rad) and below relaxed human values (about 1-4 N m/rad, Katayama & Kawato 1993),
#: which fight the far training targets.
ARM26_PASSIVE_JOINTS = dict(passive_stiffness_shoulder=0.5, passive_stiffness_elbow=0.5,
                            passive_rest_shoulder=0.0, passive_rest_elbow=math.pi / 2,
                            friction_shoulder=3.0, friction_elbow=3.0)


def arm26_musculotendon_length(muscle: Arm26Muscle, q_shoulder: float, q_elbow: float) -> float:
    """l_MT(q) of [MN-E]'s polynomial (see :class:`Arm26Muscle`)."""
    ds, de = q_shoulder - ARM26_LENGTH_Q_OFFSET[0], q_elbow - ARM26_LENGTH_Q_OFFSET[1]
    return (muscle.length_a0 + (muscle.length_a1_shoulder + muscle.length_a2_shoulder * ds) * ds
            + (muscle.length_a1_elbow + muscle.length_a2_elbow * de) * de)


def _arm26_arm_parameters() -> list[Variable]:
    seg = ARM26_SEGMENTS
    lim = ARM26_JOINT_LIMITS
    return [
        _real_param("L_upper", seg["L_upper"], "m", "Upper-arm length L1 ([MN-E], [NK00])", "positive"),
        _real_param("L_fore", seg["L_fore"], "m", "Forearm length L2 ([MN-E], [NK00])", "positive"),
        _real_param("m_upper", seg["m_upper"], "kg",
                    "Upper-arm mass m1 ([MN-E]); its inertia m1 k1^2 scales with it", "positive", True),
        _real_param("m_fore", seg["m_fore"], "kg",
                    "Forearm mass m2 ([MN-E]); its inertia m2 k2^2 scales with it", "positive", True),
        _real_param("friction_shoulder", ARM26_PASSIVE_JOINTS["friction_shoulder"], "N.m.s/rad",
                    "Viscous friction mu1 at the shoulder when passive_joints is true (arm6's; [MN-E] has none)",
                    "nonnegative"),
        _real_param("friction_elbow", ARM26_PASSIVE_JOINTS["friction_elbow"], "N.m.s/rad",
                    "Viscous friction mu2 at the elbow when passive_joints is true (arm6's; [MN-E] has none)",
                    "nonnegative"),
        _real_param("passive_stiffness_shoulder", ARM26_PASSIVE_JOINTS["passive_stiffness_shoulder"], "N.m/rad",
                    "Passive joint stiffness K1 at the shoulder: tau1 -= K1 (q1 - passive_rest_shoulder) "
                    "(when passive_joints is true; docs/plant_swap.md)", "nonnegative", True),
        _real_param("passive_stiffness_elbow", ARM26_PASSIVE_JOINTS["passive_stiffness_elbow"], "N.m/rad",
                    "Passive joint stiffness K2 at the elbow: tau2 -= K2 (q2 - passive_rest_elbow) "
                    "(when passive_joints is true; docs/plant_swap.md)", "nonnegative", True),
        _real_param("passive_rest_shoulder", ARM26_PASSIVE_JOINTS["passive_rest_shoulder"], "rad",
                    "Shoulder angle at which the passive joint torque is zero", "none", True),
        _real_param("passive_rest_elbow", ARM26_PASSIVE_JOINTS["passive_rest_elbow"], "rad",
                    "Elbow angle at which the passive joint torque is zero", "none", True),
        _real_param("q_shoulder_min", lim["q_shoulder_min"], "rad",
                    "Shoulder joint limit s_min (-90 deg: [MN-E]'s former limit; its current 0 excludes the "
                    "protocol's workspace)"),
        _real_param("q_shoulder_max", lim["q_shoulder_max"], "rad", "Shoulder joint limit s_max (135 deg, [MN-E])"),
        _real_param("q_elbow_min", lim["q_elbow_min"], "rad", "Elbow joint limit e_min (0, [MN-E])"),
        _real_param("q_elbow_max", lim["q_elbow_max"], "rad", "Elbow joint limit e_max (155 deg, [MN-E])"),
        _real_param("com_upper", seg["com_upper"], "m",
                    "Distance of the upper arm's centre of mass from the shoulder ([MN-E] l1g)", "nonnegative"),
        _real_param("com_fore", seg["com_fore"], "m",
                    "Distance of the forearm's centre of mass from the elbow ([MN-E] l2g)", "nonnegative"),
        _real_param("gyration_radius_upper", math.sqrt(seg["inertia_upper"] / seg["m_upper"]), "m",
                    "Radius of gyration k1 of the upper arm about its centre of mass: I1 = m1 k1^2 "
                    "(0.051 kg.m^2 at m1 = 1.82 kg, [MN-E])", "nonnegative"),
        _real_param("gyration_radius_fore", math.sqrt(seg["inertia_fore"] / seg["m_fore"]), "m",
                    "Radius of gyration k2 of the forearm about its centre of mass: I2 = m2 k2^2 "
                    "(0.057 kg.m^2 at m2 = 1.43 kg, [MN-E])", "nonnegative"),
    ]


def _arm26_per_muscle(name: str, unit: str | None, description: str, attribute: str,
                      constraint: str = "none") -> list[Variable]:
    return [Variable(f"{name}_{i}", "Real", "parameter",
                     f"{description} of muscle {i} ({MUSCLE_NAMES[i]}; MotorNet {muscle.motornet_name})",
                     unit, getattr(muscle, attribute), False, constraint)
            for i, muscle in enumerate(ARM26_MUSCLES)]


def _arm26_muscle_parameters() -> list[Variable]:
    """Hill muscle with rigid tendon ([MN-M] after [K10]) and activation dynamics ([MN-M] after [T03])."""
    v = _arm26_per_muscle("max_isometric_force", "N", "Maximal isometric force F_max ([MN-E])",
                          "max_isometric_force", "positive")
    v += _arm26_per_muscle("optimal_fibre_length", "m", "Optimal fibre length l_opt ([MN-E])",
                           "optimal_fibre_length", "positive")
    v += _arm26_per_muscle("tendon_slack_length", "m", "Tendon (slack) length of the rigid tendon ([MN-E])",
                           "tendon_slack_length", "nonnegative")
    v += [
        _real_param("fl_width", _ARM26_FL_WIDTH, None,
                    "Width w of the active force-length parabola f_L = 1 - ((l/l_opt - 1)/w)^2 ([MN-M])", "positive"),
        _real_param("fl_min", _ARM26_FL_MIN, None, "Floor of the active force-length factor f_L ([MN-M])",
                    "nonnegative"),
        _real_param("pe_slack_length", 1.4, None,
                    "Fibre length (in l_opt) where the passive force f_PE starts ([MN-M])", "positive"),
        _real_param("pe_unit_force_length", 1.66, None,
                    "Fibre length (in l_opt) where the quadratic passive force reaches F_max ([MN-M])", "positive"),
        _real_param("fv_a_rel", 0.41, None,
                    "Hill constant a_rel of the concentric force-velocity curve (times f_L beyond l_opt) "
                    "([MN-M], [K10])", "positive"),
        _real_param("fv_b_rel", 5.2, "1/s",
                    "Hill constant b_rel of the concentric force-velocity curve at full activation "
                    "([MN-M], [K10])", "positive"),
        _real_param("fv_q_crit", 0.3, None,
                    "Activation below which b_rel falls as (1 - 0.9 (q_crit - a)/(q_crit - 0.005))^2 ([MN-M], [K10])",
                    "positive"),
        _real_param("fv_eccentric_asymptote", 1.5, None,
                    "Lengthening force at fast stretch, in units of the isometric force a f_L ([MN-M], [K10])",
                    "positive"),
        _real_param("fv_velocity_scale", 1.0, "1/s",
                    "Fibre velocities enter the force-velocity curve in units of fv_velocity_scale l_opt: 1 as in "
                    "[K10] (optimal lengths per second); MotorNet's code divides by 10 l_opt", "positive"),
        _real_param("tau_activation", 0.015, "s",
                    "Activation time constant: da/dt = (u - a)/(tau_act (0.5 + 1.5 a)) when u > a ([MN-M], [T03])",
                    "positive"),
        _real_param("tau_deactivation", 0.05, "s",
                    "Deactivation time constant: da/dt = (u - a)(0.5 + 1.5 a)/tau_deact when u <= a ([MN-M], [T03])",
                    "positive"),
    ]
    return v


def _arm26_moment_arm_parameters() -> list[Variable]:
    v = [
        _real_param("length_q_offset_shoulder", ARM26_LENGTH_Q_OFFSET[0], "rad",
                    "Shoulder offset a3 of the musculotendon-length polynomials ([MN-E])"),
        _real_param("length_q_offset_elbow", ARM26_LENGTH_Q_OFFSET[1], "rad",
                    "Elbow offset a3 of the musculotendon-length polynomials ([MN-E])"),
    ]
    v += _arm26_per_muscle("length_a0", "m", "Musculotendon length a0 at the offset angles ([MN-E])", "length_a0")
    v += _arm26_per_muscle("length_a1_shoulder", "m", "Linear shoulder coefficient a1 (dl/dq1 at the offset, "
                           "m/rad) ([MN-E])", "length_a1_shoulder")
    v += _arm26_per_muscle("length_a2_shoulder", "m", "Quadratic shoulder coefficient a2 (m/rad^2) ([MN-E])",
                           "length_a2_shoulder")
    v += _arm26_per_muscle("length_a1_elbow", "m", "Linear elbow coefficient a1 (dl/dq2 at the offset, m/rad) "
                           "([MN-E])", "length_a1_elbow")
    v += _arm26_per_muscle("length_a2_elbow", "m", "Quadratic elbow coefficient a2 (m/rad^2) ([MN-E])",
                           "length_a2_elbow")
    return v


def _arm6_reference_moment_arms() -> list[tuple[float, float]]:
    """arm6's moment arms (-dl/dq1, -dl/dq2) at the reference pose, from its insertion points.

    A point fixed to the upper arm moves by (-y, x) per radian of q1; one fixed to the forearm also
    moves by (-(y - y_e), x - x_e) per radian of q2 about the elbow (L1, 0); trunk points stay.
    """
    L1 = BY_NAME["L_upper"].start
    out = []
    for (prox, dist), on_prox, on_dist in zip(_INSERTION_POINTS, PROXIMAL_SEGMENTS, DISTAL_SEGMENTS):
        length = math.dist(prox, dist)
        ux, uy = (dist[0] - prox[0]) / length, (dist[1] - prox[1]) / length

        def motion(point, segment):
            by_q1 = (0.0, 0.0) if segment == "trunk" else (-point[1], point[0])
            by_q2 = (-point[1], point[0] - L1) if segment == "forearm" else (0.0, 0.0)
            return by_q1, by_q2

        (p1, p2), (d1, d2) = motion(prox, on_prox), motion(dist, on_dist)
        out.append((-(ux * (d1[0] - p1[0]) + uy * (d1[1] - p1[1])),
                    -(ux * (d2[0] - p2[0]) + uy * (d2[1] - p2[1]))))
    return out


def _arm26_reference_state() -> tuple[list[float], list[tuple[float, float]], list[float]]:
    """arm26's fibre lengths, moment arms (-dl/dq) and isometric force per unit excitation
    (F_max f_L) at the reference pose."""
    d1, d2 = REFERENCE_POSE[0] - ARM26_LENGTH_Q_OFFSET[0], REFERENCE_POSE[1] - ARM26_LENGTH_Q_OFFSET[1]
    fibre = [arm26_musculotendon_length(m, *REFERENCE_POSE) - m.tendon_slack_length for m in ARM26_MUSCLES]
    arms = [(-(m.length_a1_shoulder + 2 * m.length_a2_shoulder * d1), -(m.length_a1_elbow + 2 * m.length_a2_elbow * d2))
            for m in ARM26_MUSCLES]
    force = [m.max_isometric_force * max(1.0 - ((fl / m.optimal_fibre_length - 1.0) / _ARM26_FL_WIDTH) ** 2,
                                         _ARM26_FL_MIN)
             for m, fl in zip(ARM26_MUSCLES, fibre)]
    return fibre, arms, force


#: arm6's isometric tension per unit alpha at l = l0: g K_SE / (K_SE + K_PE) (eq:hill1 at rest).
_ARM6_TENSION_PER_ALPHA = tuple(g * _ARM6_K_SE / (_ARM6_K_SE + _ARM6_K_PE) for g in _MUSCLE_GAIN)


def arm26_excitation_scale() -> tuple[float, ...]:
    """Per muscle, the excitation u = s alpha that gives arm26 arm6's isometric joint torque per
    unit brain alpha at the reference pose: s = (T6 |r6|) / (F_max f_L |r26|), T6 = g K_SE/(K_SE +
    K_PE), |r| the norm of the two moment arms. ``models/portmaps/arm26.toml`` applies it."""
    _, arms26, force26 = _arm26_reference_state()
    return tuple(round(t6 * math.hypot(*r6) / (f26 * math.hypot(*r26)), 4)
                 for t6, r6, f26, r26 in zip(_ARM6_TENSION_PER_ALPHA, _arm6_reference_moment_arms(), force26, arms26))


def _arm26_afferent_gains() -> tuple[tuple[float, ...], tuple[float, ...], float]:
    """g_Ia, g_II and T0_Ib of arm26, scaled from arm6's so that the brain sees comparable afferents.

    At rest, eq:Ia and eq:II are g times a linear function of l - c l0 (c = the bag fractions),
    so each equals g l0 times a function of l/l0: giving muscle i the product g l0 of arm6's
    muscle i makes both plants' afferents equal at the reference pose and for equal relative
    stretch. With the port map's excitation scale (:func:`arm26_excitation_scale`) a unit of alpha
    gives arm6's joint torque, so arm26's tension is arm6's times |r6|/|r26|; T0_Ib is arm6's 10 N
    times the geometric mean of that ratio, so that Ib = log(T/T0 + 1) spans arm6's range.
    """
    arm6_rest = [math.dist(prox, dist) for prox, dist in _INSERTION_POINTS]
    arm26_rest, arms26, _ = _arm26_reference_state()
    g_Ia = tuple(round(g * l6 / l26, 3) for g, l6, l26 in zip(_G_IA, arm6_rest, arm26_rest))
    g_II = tuple(round(g * l6 / l26, 3) for g, l6, l26 in zip(_G_II, arm6_rest, arm26_rest))
    ratios = [math.hypot(*r6) / math.hypot(*r26) for r6, r26 in zip(_arm6_reference_moment_arms(), arms26)]
    T0 = round(10.0 * math.exp(sum(math.log(x) for x in ratios) / len(ratios)), 1)
    return g_Ia, g_II, T0


def _build_table(muscle_model: str = "viscoelastic") -> list[Variable]:
    """The variables of a plant with the given muscle model (a key of :data:`MUSCLE_MODELS`).

    The ``viscoelastic`` table is arm6's; ``hill_rigid_tendon`` (arm26) keeps every input, output
    and shared parameter in the same order and replaces arm6's muscle and insertion-point
    parameters with its own (segment inertia, Hill muscle, moment-arm polynomials).
    """
    if muscle_model not in MUSCLE_MODELS:
        raise ValueError(f"unknown muscle model {muscle_model!r}; known: {', '.join(MUSCLE_MODELS)}")
    hill = muscle_model == "hill_rigid_tendon"
    v: list[Variable] = []
    # Inputs: the alpha motoneuron activity I of eq:hill1.
    if hill:
        v += _per_muscle("alpha", "Excitation u in [0, 1] (alpha motoneuron activity; values outside are clipped) "
                         "driving the first-order activation dynamics", type="Real", causality="input", start=0.0)
    else:
        v += _per_muscle("alpha", "Excitation I (alpha motoneuron activity, dimensionless) in eq:hill1",
                         type="Real", causality="input", start=0.0)

    # Outputs: afferents first (the brain's A-population order is Ib, Ia, II).
    v += _outputs("Ib", None, "Golgi tendon organ afferent Ib (eq:gto2 state)")
    v += _outputs("Ia", None, "Spindle afferent Ia (eq:Ia)")
    v += _outputs("II", None, "Spindle afferent II (eq:II)")
    v += [
        Variable("q_shoulder", "Real", "output", "Shoulder angle q1 from the +x axis", "rad"),
        Variable("q_elbow", "Real", "output", "Elbow angle q2 relative to the upper arm", "rad"),
        Variable("qd_shoulder", "Real", "output", "Shoulder angular velocity dq1/dt", "rad/s"),
        Variable("qd_elbow", "Real", "output", "Elbow angular velocity dq2/dt (relative)", "rad/s"),
        Variable("hand_x", "Real", "output", "Hand x coordinate (shoulder at the origin)", "m"),
        Variable("hand_y", "Real", "output", "Hand y coordinate (shoulder at the origin)", "m"),
        Variable("elbow_x", "Real", "output", "Elbow x coordinate", "m"),
        Variable("elbow_y", "Real", "output", "Elbow y coordinate", "m"),
    ]
    if hill:
        v += _outputs("length", "m", "Fibre length l = musculotendon length - tendon slack length (rigid tendon)")
        v += _outputs("velocity", "m/s", "Fibre velocity dl/dt (rigid tendon: the musculotendon velocity)")
        v += _outputs("tension", "N", "Muscle force F_max (a f_L f_V + f_PE) of the Hill muscle")
    else:
        v += _outputs("length", "m", "Length l (distance between insertion points)")
        v += _outputs("velocity", "m/s",
                      "Velocity v used by eq:hill1/eq:hill2/eq:II: true dl/dt, or the original code's "
                      "forearm quirk when legacy_forearm_velocity is true")
        v += _outputs("tension", "N", "Extrafusal tension T (eq:hill1 state)")
    v += _outputs("tension_static_bag", "N", "Static bag fibre tension T^s (eq:hill2 state)")
    v += _outputs("tension_dynamic_bag", "N", "Dynamic bag fibre tension T^d (eq:hill2 state)")
    v += _outputs("moment_arm_shoulder", "m", "Shoulder moment arm -dl/dq1 (positive: raises q1)")
    v += _outputs("moment_arm_elbow", "m", "Elbow moment arm -dl/dq2 (positive: raises q2)")
    point = "drawing point (docs/plant_swap.md: offset from the joints by the moment arms)" if hill else \
        "insertion point"
    v += _outputs("prox_x", "m", f"Current x of the proximal {point}")
    v += _outputs("prox_y", "m", f"Current y of the proximal {point}")
    v += _outputs("dist_x", "m", f"Current x of the distal {point}")
    v += _outputs("dist_y", "m", f"Current y of the distal {point}")

    if hill:
        v += _arm26_arm_parameters()
    else:
        # Arm (notes 1.1).
        v += [
            _real_param("L_upper", 0.3, "m", "Upper-arm length L1", "positive"),
            _real_param("L_fore", 0.3, "m", "Forearm length L2", "positive"),
            _real_param("m_upper", 1.0, "kg", "Upper-arm mass m1 (uniform rod, I = m L^2/12)", "positive", True),
            _real_param("m_fore", 1.0, "kg", "Forearm mass m2 (uniform rod, I = m L^2/12)", "positive", True),
            _real_param("friction_shoulder", 3.0, "N.m.s/rad", "Viscous friction mu1 at the shoulder", "nonnegative"),
            _real_param("friction_elbow", 3.0, "N.m.s/rad", "Viscous friction mu2 at the elbow", "nonnegative"),
            _real_param("q_shoulder_min", -0.8, "rad", "Shoulder joint limit s_min"),
            _real_param("q_shoulder_max", math.pi - 0.1, "rad", "Shoulder joint limit s_max"),
            _real_param("q_elbow_min", -0.1, "rad", "Elbow joint limit e_min"),
            _real_param("q_elbow_max", 5.0 * math.pi / 6.0, "rad", "Elbow joint limit e_max"),
        ]
    v += [
        _real_param("limit_torque_gain", 0.01, None,
                    "l_torque: each joint limit adds the torque (l_torque/|distance to the limit|)^2 [N.m]",
                    "nonnegative"),
        _real_param("limit_viscosity_gain", 0.01, "s/rad",
                    "l_visco: each joint's friction grows by l_visco times its two limit torques",
                    "nonnegative"),
        _real_param("q_shoulder_start", REFERENCE_POSE[0], "rad", "Initial shoulder angle q1(0)"),
        _real_param("q_elbow_start", REFERENCE_POSE[1], "rad", "Initial elbow angle q2(0)"),
        _real_param("qd_shoulder_start", 0.0, "rad/s", "Initial shoulder angular velocity"),
        _real_param("qd_elbow_start", 0.0, "rad/s", "Initial elbow angular velocity"),
    ]
    if hill:
        v += _arm26_muscle_parameters()
    else:
        # Extrafusal Hill muscle (eq:hill1, notes 2.1).
        v += [
            _real_param("K_SE", _ARM6_K_SE, "N/m", "Series elasticity K_SE of eq:hill1", "positive"),
            _real_param("K_PE", _ARM6_K_PE, "N/m", "Parallel elasticity K_PE of eq:hill1", "nonnegative"),
            _real_param("b_muscle", 1.0, "N.s/m", "Parallel damping b of eq:hill1", "positive"),
        ]
        v += _per_muscle("muscle_gain", "Input gain g (eq:hill1, notes 2.1)", type="Real",
                         causality="parameter", unit="N", starts=_MUSCLE_GAIN, constraint="nonnegative")
    # Bag fibres (eq:hill2, notes 2.2).
    v += [
        _real_param("K_SE_static", 2.0, "N/m", "Static bag series elasticity K_SE^s", "positive"),
        _real_param("K_PE_static", 2.0, "N/m", "Static bag parallel elasticity K_PE^s", "positive"),
        _real_param("b_static", 0.5, "N.s/m", "Static bag damping b^s", "positive"),
        _real_param("K_SE_dynamic", 1.0, "N/m", "Dynamic bag series elasticity K_SE^d", "positive"),
        _real_param("K_PE_dynamic", 0.2, "N/m", "Dynamic bag parallel elasticity K_PE^d", "nonnegative"),
        _real_param("b_dynamic", 2.0, "N.s/m", "Dynamic bag damping b^d", "positive"),
        _real_param("l0_static_fraction", 0.7, None, "Static bag rest length l_0^s as a fraction of l0",
                    "nonnegative"),
        _real_param("l0_dynamic_fraction", 0.8, None, "Dynamic bag rest length l_0^d as a fraction of l0",
                    "nonnegative"),
    ]
    # Afferents (eq:Ia, eq:II, eq:gto1, eq:gto2; notes 2.3).
    g_Ia, g_II, T0_Ib = (_arm26_afferent_gains() if hill else (_G_IA, _G_II, 10.0))
    v += _per_muscle("g_Ia", "Ia gain g_Ia (eq:Ia, notes 2.3)", type="Real", causality="parameter",
                     unit="1/m", starts=g_Ia)
    v += [_real_param("f_s_Ia", 0.1, None, "Static-bag fraction f_s^Ia of eq:Ia")]
    v += _per_muscle("g_II", "II gain g_II (eq:II, notes 2.3)", type="Real", causality="parameter",
                     unit="1/m", starts=g_II)
    v += [
        _real_param("f_s_II", 0.5, None, "Serial fraction f_s^II of eq:II"),
        _real_param("g_Ib", 1.0, None, "GTO gain g_Ib of eq:gto1"),
        _real_param("T0_Ib", T0_Ib, "N", "GTO tension scale T_0 of eq:gto1", "positive"),
        _real_param("tau_Ib", 0.05, "s", "GTO time constant tau_Ib of eq:gto2", "positive"),
    ]
    if hill:
        v += _arm26_moment_arm_parameters()
    else:
        # Insertion points in the reference pose q = (0, pi/2) (notes 1.2).
        for end, index in (("prox", 0), ("dist", 1)):
            for axis, k in (("x", 0), ("y", 1)):
                segments = PROXIMAL_SEGMENTS if end == "prox" else DISTAL_SEGMENTS
                for i in range(N_MUSCLES):
                    v.append(_real_param(
                        f"insertion_{end}_{axis}_{i}", _INSERTION_POINTS[i][index][k], "m",
                        f"{'Proximal' if end == 'prox' else 'Distal'} insertion point {axis} of muscle {i} "
                        f"({MUSCLE_NAMES[i]}) in the reference pose, fixed to the "
                        f"{segments[i]}"))
        # The segment lengths the points above are given for: with other L_upper, L_fore the points
        # move with their segments (an arm scaled, not muscles detached from it).
        v += [
            _real_param("insertion_L_upper", 0.3, "m",
                        "Upper-arm length the insertion points are given for: upper-arm points slide along "
                        "the upper arm by L_upper / insertion_L_upper, forearm points keep their offset from "
                        "the elbow", "positive"),
            _real_param("insertion_L_fore", 0.3, "m",
                        "Forearm length the insertion points are given for: forearm points slide along the "
                        "forearm by L_fore / insertion_L_fore", "positive"),
        ]
    # Integrator (adaptive Dormand-Prince 5(4), RMS error norm as in SciPy's RK45).
    v += [
        _real_param("rel_tol", 1e-8, None, "Relative tolerance of the Dormand-Prince 5(4) integrator",
                    "positive"),
        _real_param("abs_tol", 1e-8, None, "Absolute tolerance of the Dormand-Prince 5(4) integrator",
                    "positive"),
        Variable("max_steps", "Integer", "parameter",
                 "Most Dormand-Prince step attempts per doStep before fmi2Error", None, 100000,
                 constraint="positive"),
    ]
    if not hill:
        v.append(Variable("legacy_forearm_velocity", "Boolean", "parameter",
                          "Reproduce the original code's forearm-velocity quirk (notes 1.2) instead of true dl/dt",
                          None, False))
    v += [
        Variable("joint_limits", "Boolean", "parameter",
                 "Apply the joint-limit torques and viscosity of notes 1.1", None, True),
        Variable("muscle_torques", "Boolean", "parameter",
                 "Let muscle tensions act on the arm (false: the muscles are computed but exert no torque)",
                 None, True),
    ]
    if hill:
        v.append(Variable("passive_joints", "Boolean", "parameter",
                          "Passive joint impedance on: the springs passive_stiffness_* and the friction "
                          "friction_* (false: none, MotorNet's arm; docs/plant_swap.md)", None, True))
    rest = "Fibre rest length l0 (reference pose q = (0, pi/2)), the bag fibres' reference" if hill else \
        "Rest length l0 (reference pose q = (0, pi/2))"
    v += _per_muscle("rest_length", rest, type="Real", causality="calculatedParameter", unit="m")
    return _assign_value_references(v)


def _assign_value_references(variables: list[Variable]) -> list[Variable]:
    counters = {t: 0 for t in TYPES}
    out = []
    for var in variables:
        if var.type not in TYPES or var.causality not in CAUSALITIES or var.constraint not in CONSTRAINTS:
            raise ValueError(f"variable {var.name}: bad type, causality or constraint")
        out.append(Variable(**{**var.__dict__, "vr": counters[var.type]}))
        counters[var.type] += 1
    names = [var.name for var in out]
    if len(set(names)) != len(names):
        raise ValueError("variable names in plant_fmu.variables are not unique")
    return out


#: arm6's variable table (muscle model ``viscoelastic``); :func:`table` gives any variant's.
VARIABLES: tuple[Variable, ...] = tuple(_build_table("viscoelastic"))
BY_NAME: dict[str, Variable] = {v.name: v for v in VARIABLES}
_MODEL_TABLES: dict[str, tuple[Variable, ...]] = {
    "viscoelastic": VARIABLES,
    "hill_rigid_tendon": tuple(_build_table("hill_rigid_tendon")),
}


ARM6_DESCRIPTION = ("Planar arm (compound double pendulum) with 6 Hill muscles, spindles (Ia, II) and "
                    "Golgi tendon organs (Ib), after Verduzco-Flores and De Schutter (eLife 2022)")


@dataclass(frozen=True)
class PlantVariant:
    """A plant built from the C sources of one muscle model (a key of :data:`MUSCLE_MODELS`).

    ``start_values`` overrides the start values of parameters of that model's table; the FMU file
    is ``models/<model_identifier>.fmu`` and its binary ``<model_identifier>.so``.
    """

    model_identifier: str
    description: str
    start_values: tuple[tuple[str, float], ...] = ()
    muscle_model: str = "viscoelastic"


def _alt_start_values() -> tuple[tuple[str, float], ...]:
    L1, L2 = 0.28, 0.34
    gain_factor = 1.3
    values = {"L_upper": L1, "L_fore": L2, "m_upper": 1.4, "m_fore": 0.8}
    values.update({f"muscle_gain_{i}": round(gain_factor * g, 6) for i, g in enumerate(_MUSCLE_GAIN)})
    return tuple(values.items())


#: The plants built from these sources. ``arm6_alt`` is the "second plant" of issue 7: a shorter
#: upper arm and longer forearm (0.28 m / 0.34 m), a heavier upper arm and lighter forearm
#: (1.4 kg / 0.8 kg) and 1.3 times the muscle gains g; the center-out targets (0.3, 0.3) +- 0.1 m
#: stay inside its workspace and joint limits.
VARIANTS: dict[str, PlantVariant] = {
    "arm6": PlantVariant(MODEL_IDENTIFIER, ARM6_DESCRIPTION),
    "arm6_alt": PlantVariant(
        "arm6_alt",
        "Variant of arm6 (same equations and variables): L1 = 0.28 m, L2 = 0.34 m, m1 = 1.4 kg, "
        "m2 = 0.8 kg, muscle gains g x 1.3",
        _alt_start_values()),
    "arm26": PlantVariant(
        "arm26",
        "Two-joint, six-muscle planar arm of MotorNet's RigidTendonArm26 (skeleton after Nijhof & "
        "Kouwenhoven 2000, Hill muscles after Kistemaker et al. 2010, rigid tendons, polynomial moment arms) "
        "with arm6's spindles (Ia, II) and Golgi tendon organs (Ib) on each fibre",
        muscle_model="hill_rigid_tendon"),
}


def plant_variant(name: str) -> PlantVariant:
    """The :class:`PlantVariant` called ``name`` (a key of :data:`VARIANTS`)."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(f"unknown plant variant {name!r}; known: {', '.join(VARIANTS)}") from None


def table(variant: str = MODEL_IDENTIFIER) -> tuple[Variable, ...]:
    """The variable table of a variant: its muscle model's table with the variant's start values."""
    info = plant_variant(variant)
    variables = _MODEL_TABLES[info.muscle_model]
    overrides = dict(info.start_values)
    if not overrides:
        return variables
    by_name = {v.name: v for v in variables}
    bad = [n for n in overrides if n not in by_name or by_name[n].causality != "parameter"]
    if bad:
        raise ValueError(f"variant {variant}: {bad} are not parameters of the variable table")
    return tuple(replace(v, start=overrides[v.name]) if v.name in overrides else v for v in variables)


def c_source_files(variant: str = MODEL_IDENTIFIER) -> tuple[str, ...]:
    """The C files a variant's FMU is built from: the common ones, its muscle model's, the generated tables."""
    return _COMMON_C_SOURCES + MUSCLE_MODELS[plant_variant(variant).muscle_model] + (GENERATED_TABLES,)


def variables_of(type_: str, variant: str = MODEL_IDENTIFIER) -> list[Variable]:
    return [v for v in table(variant) if v.type == type_]


def guid(variant: str = MODEL_IDENTIFIER) -> str:
    """A GUID derived from the table, so a binary and a modelDescription.xml of one table match."""
    digest = hashlib.sha256(repr([v.__dict__ for v in table(variant)]).encode()).hexdigest()
    return f"{{{digest[:8]}-{digest[8:12]}-{digest[12:16]}-{digest[16:20]}-{digest[20:32]}}}"


# --- units: name -> SI base-unit exponents ---------------------------------------------------------
_UNITS = {
    "m": dict(m=1),
    "kg": dict(kg=1),
    "s": dict(s=1),
    "rad": dict(rad=1),
    "rad/s": dict(rad=1, s=-1),
    "m/s": dict(m=1, s=-1),
    "N": dict(kg=1, m=1, s=-2),
    "N/m": dict(kg=1, s=-2),
    "N.s/m": dict(kg=1, s=-1),
    "N.m.s/rad": dict(kg=1, m=2, s=-1, rad=-1),
    "N.m/rad": dict(kg=1, m=2, s=-2, rad=-1),
    "s/rad": dict(s=1, rad=-1),
    "1/m": dict(m=-1),
    "1/s": dict(s=-1),
}


def _format_start(v: Variable) -> str:
    if v.type == "Real":
        return repr(float(v.start))
    if v.type == "Boolean":
        return "true" if v.start else "false"
    return str(int(v.start))


def model_description_xml(variant: str = MODEL_IDENTIFIER) -> str:
    """``modelDescription.xml`` (FMI 2.0 Co-Simulation) generated from the variant's table."""
    info = plant_variant(variant)
    variables = table(variant)
    used_units = sorted({v.unit for v in variables if v.unit})
    unknown = [u for u in used_units if u not in _UNITS]
    if unknown:
        raise ValueError(f"units without a definition: {unknown}")
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(info.model_identifier)} '
        f'guid={quoteattr(guid(variant))}',
        f'  description={quoteattr(info.description)}',
        '  generationTool="plant_fmu.variables" variableNamingConvention="flat" numberOfEventIndicators="0">',
        f'  <CoSimulation modelIdentifier={quoteattr(info.model_identifier)} '
        'canHandleVariableCommunicationStepSize="true" '
        'canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="false" '
        'canInterpolateInputs="false" maxOutputDerivativeOrder="0" providesDirectionalDerivative="false">',
        "    <SourceFiles>",
    ]
    lines += [f'      <File name="{name}"/>' for name in c_source_files(variant)]
    lines += ["    </SourceFiles>", "  </CoSimulation>", "  <UnitDefinitions>"]
    for unit in used_units:
        attrs = " ".join(f'{k}="{e}"' for k, e in _UNITS[unit].items())
        lines.append(f'    <Unit name="{unit}"><BaseUnit {attrs}/></Unit>')
    lines += [
        "  </UnitDefinitions>",
        "  <LogCategories>",
        '    <Category name="logStatusError" description="Errors: invalid values, failed steps"/>',
        '    <Category name="logAll" description="All messages"/>',
        "  </LogCategories>",
        '  <DefaultExperiment startTime="0.0" stopTime="5.0" stepSize="0.01"/>',
        "  <ModelVariables>",
    ]
    index_of = {}
    for n, v in enumerate(variables, start=1):
        index_of[v.name] = n
        attrs = (f'name={quoteattr(v.name)} valueReference="{v.vr}" causality="{v.causality}" '
                 f'variability="{v.variability}"')
        if v.initial:
            attrs += f' initial="{v.initial}"'
        attrs += f" description={quoteattr(v.description)}"
        inner = []
        if v.unit:
            inner.append(f'unit="{v.unit}"')
        if v.start is not None and v.initial != "calculated":
            inner.append(f'start="{_format_start(v)}"')
        lines.append(f"    <!-- index {n} --><ScalarVariable {attrs}><{v.type} {' '.join(inner)}/></ScalarVariable>")
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    lines += [f'      <Unknown index="{index_of[v.name]}"/>' for v in variables if v.causality == "output"]
    lines += ["    </Outputs>", "    <InitialUnknowns>"]
    lines += [f'      <Unknown index="{index_of[v.name]}"/>' for v in variables
              if v.causality in ("output", "calculatedParameter")]
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


#: C files of the FMU, in plant_fmu/src plus the two generated ones.
GENERATED_HEADER = "arm6_variables.h"
GENERATED_TABLES = "arm6_variables.c"
_COMMON_C_SOURCES = ("arm_dynamics.c", "muscles.c", "dopri5.c", "model.c", "fmi2_arm6.c")
#: arm6's C files (every variant's: :func:`c_source_files`).
C_SOURCE_FILES = _COMMON_C_SOURCES + MUSCLE_MODELS["viscoelastic"] + (GENERATED_TABLES,)

_KIND_ENUM = {
    ("input", False): "ARM6_KIND_INPUT",
    ("output", False): "ARM6_KIND_OUTPUT",
    ("parameter", False): "ARM6_KIND_PARAMETER",
    ("parameter", True): "ARM6_KIND_TUNABLE",
    ("calculatedParameter", False): "ARM6_KIND_CALCULATED",
}


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_double(value: float) -> str:
    return repr(float(value))


def c_header(variant: str = MODEL_IDENTIFIER) -> str:
    """``arm6_variables.h``: value references, counts, GUID, and declarations of the tables."""
    out = [
        "/* Generated by plant_fmu/variables.py: do not edit. */",
        "#ifndef ARM6_VARIABLES_H",
        "#define ARM6_VARIABLES_H",
        "",
        f"#define ARM6_MODEL_IDENTIFIER {_c_string(plant_variant(variant).model_identifier)}",
        f"#define ARM6_GUID {_c_string(guid(variant))}",
        f"#define ARM6_N_MUSCLES {N_MUSCLES}",
        f"#define ARM6_REFERENCE_Q_SHOULDER {_c_double(REFERENCE_POSE[0])}",
        f"#define ARM6_REFERENCE_Q_ELBOW {_c_double(REFERENCE_POSE[1])}",
        "",
        "typedef enum { ARM6_KIND_INPUT, ARM6_KIND_OUTPUT, ARM6_KIND_PARAMETER, ARM6_KIND_TUNABLE, "
        "ARM6_KIND_CALCULATED } Arm6Kind;",
        "typedef enum { ARM6_CONSTRAINT_NONE, ARM6_CONSTRAINT_POSITIVE, ARM6_CONSTRAINT_NONNEGATIVE } "
        "Arm6Constraint;",
        "",
    ]
    insertion_points = plant_variant(variant).muscle_model == "viscoelastic"
    if insertion_points:
        out += ["typedef enum { ARM6_SEGMENT_TRUNK, ARM6_SEGMENT_UPPER, ARM6_SEGMENT_FORE } Arm6Segment;", ""]
    for type_ in TYPES:
        group = variables_of(type_, variant)
        out.append(f"#define ARM6_N_{type_.upper()} {len(group)}")
        out += [f"#define {v.c_name} {v.vr}" for v in group]
        out.append("")
    # Per-muscle groups are contiguous: a macro indexes them by muscle.
    by_name = {v.name: v for v in table(variant)}
    for prefix in sorted({v.name.rsplit("_", 1)[0] for v in table(variant) if v.name.endswith("_0")}):
        first = by_name[f"{prefix}_0"]
        if [by_name[f"{prefix}_{i}"].vr for i in range(N_MUSCLES)] != list(range(first.vr, first.vr + N_MUSCLES)):
            raise ValueError(f"per-muscle group {prefix} is not contiguous")
        out.append(f"#define ARM6_VR_{prefix.upper()}(i) ({first.vr} + (i))")
    out.append("")
    for type_, ctype in (("Real", "double"), ("Integer", "int"), ("Boolean", "int")):
        t = type_.lower()
        out += [
            f"extern const char *const arm6_{t}_names[ARM6_N_{type_.upper()}];",
            f"extern const {ctype} arm6_{t}_start[ARM6_N_{type_.upper()}];",
            f"extern const Arm6Kind arm6_{t}_kind[ARM6_N_{type_.upper()}];",
            f"extern const Arm6Constraint arm6_{t}_constraint[ARM6_N_{type_.upper()}];",
        ]
    if insertion_points:
        out += [
            "",
            "/* Segment carrying each muscle's proximal and distal insertion point. */",
            "extern const Arm6Segment arm6_proximal_segment[ARM6_N_MUSCLES];",
            "extern const Arm6Segment arm6_distal_segment[ARM6_N_MUSCLES];",
        ]
    out += ["", "#endif", ""]
    return "\n".join(out)


def c_tables(variant: str = MODEL_IDENTIFIER) -> str:
    """``arm6_variables.c``: names, start values, kinds and constraints indexed by value reference."""
    out = ["/* Generated by plant_fmu/variables.py: do not edit. */", f'#include "{GENERATED_HEADER}"', ""]
    for type_ in TYPES:
        group = variables_of(type_, variant)
        t = type_.lower()
        ctype = "double" if type_ == "Real" else "int"

        def start(v: Variable, type_: str = type_) -> str:
            if v.start is None:
                return "0.0" if type_ == "Real" else "0"
            if type_ == "Real":
                return _c_double(v.start)
            return str(int(v.start))

        out.append(f"const char *const arm6_{t}_names[ARM6_N_{type_.upper()}] = {{")
        out += [f"    {_c_string(v.name)}," for v in group]
        out.append("};")
        out.append(f"const {ctype} arm6_{t}_start[ARM6_N_{type_.upper()}] = {{")
        out += [f"    {start(v)}, /* {v.name} */" for v in group]
        out.append("};")
        out.append(f"const Arm6Kind arm6_{t}_kind[ARM6_N_{type_.upper()}] = {{")
        out += [f"    {_KIND_ENUM[(v.causality, v.tunable)]}," for v in group]
        out.append("};")
        out.append(f"const Arm6Constraint arm6_{t}_constraint[ARM6_N_{type_.upper()}] = {{")
        out += [f"    ARM6_CONSTRAINT_{v.constraint.upper()}," for v in group]
        out.append("};")
        out.append("")
    for which, segments in (("proximal", PROXIMAL_SEGMENTS), ("distal", DISTAL_SEGMENTS)):
        if plant_variant(variant).muscle_model != "viscoelastic":
            break
        out.append(f"const Arm6Segment arm6_{which}_segment[ARM6_N_MUSCLES] = {{")
        out.append("    " + ", ".join(_SEGMENT_ENUM[seg] for seg in segments))
        out.append("};")
    out.append("")
    return "\n".join(out)


def names(prefix: str) -> list[str]:
    """The 6 per-muscle names ``prefix_0`` .. ``prefix_5``."""
    return [f"{prefix}_{i}" for i in range(N_MUSCLES)]
