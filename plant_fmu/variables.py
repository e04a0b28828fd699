"""The one table of FMU variables of the arm6 plant.

Both ``modelDescription.xml`` and the C value-reference header (``arm6_variables.h`` with its tables
in ``arm6_variables.c``) are generated from :data:`VARIABLES` at build time, so they cannot drift.
:data:`VARIANTS` are other plants built from the same C sources and the same variables with other
start values (``arm6_alt``: other segment lengths, masses and muscle gains); every generator takes
the variant's name.
Parameter values follow ``model-notes.md`` sections 1 and 2 where they differ from the paper's
appendix table (the muscle gains g, g_Ia and g_II).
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


def _build_table() -> list[Variable]:
    v: list[Variable] = []
    # Inputs: the alpha motoneuron activity I of eq:hill1.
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
    v += _outputs("length", "m", "Length l (distance between insertion points)")
    v += _outputs("velocity", "m/s",
                  "Velocity v used by eq:hill1/eq:hill2/eq:II: true dl/dt, or the original code's "
                  "forearm quirk when legacy_forearm_velocity is true")
    v += _outputs("tension", "N", "Extrafusal tension T (eq:hill1 state)")
    v += _outputs("tension_static_bag", "N", "Static bag fibre tension T^s (eq:hill2 state)")
    v += _outputs("tension_dynamic_bag", "N", "Dynamic bag fibre tension T^d (eq:hill2 state)")
    v += _outputs("moment_arm_shoulder", "m", "Shoulder moment arm -dl/dq1 (positive: raises q1)")
    v += _outputs("moment_arm_elbow", "m", "Elbow moment arm -dl/dq2 (positive: raises q2)")
    v += _outputs("prox_x", "m", "Current x of the proximal insertion point")
    v += _outputs("prox_y", "m", "Current y of the proximal insertion point")
    v += _outputs("dist_x", "m", "Current x of the distal insertion point")
    v += _outputs("dist_y", "m", "Current y of the distal insertion point")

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
    # Extrafusal Hill muscle (eq:hill1, notes 2.1).
    v += [
        _real_param("K_SE", 20.0, "N/m", "Series elasticity K_SE of eq:hill1", "positive"),
        _real_param("K_PE", 20.0, "N/m", "Parallel elasticity K_PE of eq:hill1", "nonnegative"),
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
    v += _per_muscle("g_Ia", "Ia gain g_Ia (eq:Ia, notes 2.3)", type="Real", causality="parameter",
                     unit="1/m", starts=_G_IA)
    v += [_real_param("f_s_Ia", 0.1, None, "Static-bag fraction f_s^Ia of eq:Ia")]
    v += _per_muscle("g_II", "II gain g_II (eq:II, notes 2.3)", type="Real", causality="parameter",
                     unit="1/m", starts=_G_II)
    v += [
        _real_param("f_s_II", 0.5, None, "Serial fraction f_s^II of eq:II"),
        _real_param("g_Ib", 1.0, None, "GTO gain g_Ib of eq:gto1"),
        _real_param("T0_Ib", 10.0, "N", "GTO tension scale T_0 of eq:gto1", "positive"),
        _real_param("tau_Ib", 0.05, "s", "GTO time constant tau_Ib of eq:gto2", "positive"),
    ]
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
    # Integrator (adaptive Dormand-Prince 5(4), RMS error norm as in SciPy's RK45).
    v += [
        _real_param("rel_tol", 1e-8, None, "Relative tolerance of the Dormand-Prince 5(4) integrator",
                    "positive"),
        _real_param("abs_tol", 1e-8, None, "Absolute tolerance of the Dormand-Prince 5(4) integrator",
                    "positive"),
        Variable("max_steps", "Integer", "parameter",
                 "Most Dormand-Prince step attempts per doStep before fmi2Error", None, 100000,
                 constraint="positive"),
        Variable("legacy_forearm_velocity", "Boolean", "parameter",
                 "Reproduce the original code's forearm-velocity quirk (notes 1.2) instead of true dl/dt",
                 None, False),
        Variable("joint_limits", "Boolean", "parameter",
                 "Apply the joint-limit torques and viscosity of notes 1.1", None, True),
        Variable("muscle_torques", "Boolean", "parameter",
                 "Let muscle tensions act on the arm (false: the muscles are computed but exert no torque)",
                 None, True),
    ]
    v += _per_muscle("rest_length", "Rest length l0 (reference pose q = (0, pi/2))", type="Real",
                     causality="calculatedParameter", unit="m")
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


VARIABLES: tuple[Variable, ...] = tuple(_build_table())
BY_NAME: dict[str, Variable] = {v.name: v for v in VARIABLES}


ARM6_DESCRIPTION = ("Planar arm (compound double pendulum) with 6 Hill muscles, spindles (Ia, II) and "
                    "Golgi tendon organs (Ib), after Verduzco-Flores and De Schutter (eLife 2022)")


@dataclass(frozen=True)
class PlantVariant:
    """A plant built from the same C sources and variable table with other start values.

    ``start_values`` overrides the start values of parameters of :data:`VARIABLES`; the FMU file is
    ``models/<model_identifier>.fmu`` and its binary ``<model_identifier>.so``.
    """

    model_identifier: str
    description: str
    start_values: tuple[tuple[str, float], ...] = ()


def _scaled_insertion_points(L1: float, L2: float) -> dict[str, float]:
    """Reference-pose insertion points moved with their segments when L1, L2 replace the arm6 0.3 m:
    upper-arm points slide along the upper arm in proportion to L1; forearm points keep their offset
    across the forearm and slide along it in proportion to L2, from the elbow at (L1, 0)."""
    L1_ref, L2_ref = BY_NAME["L_upper"].start, BY_NAME["L_fore"].start
    out = {}
    for end, segments in (("prox", PROXIMAL_SEGMENTS), ("dist", DISTAL_SEGMENTS)):
        for i, segment in enumerate(segments):
            x, y = BY_NAME[f"insertion_{end}_x_{i}"].start, BY_NAME[f"insertion_{end}_y_{i}"].start
            if segment == "upper arm":
                x = x * L1 / L1_ref
            elif segment == "forearm":
                x, y = L1 + (x - L1_ref), y * L2 / L2_ref
            out[f"insertion_{end}_x_{i}"] = round(x, 9)
            out[f"insertion_{end}_y_{i}"] = round(y, 9)
    return out


def _alt_start_values() -> tuple[tuple[str, float], ...]:
    L1, L2 = 0.28, 0.34
    gain_factor = 1.3
    values = {"L_upper": L1, "L_fore": L2, "m_upper": 1.4, "m_fore": 0.8}
    values.update({f"muscle_gain_{i}": round(gain_factor * g, 6) for i, g in enumerate(_MUSCLE_GAIN)})
    values.update(_scaled_insertion_points(L1, L2))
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
}


def plant_variant(name: str) -> PlantVariant:
    """The :class:`PlantVariant` called ``name`` (a key of :data:`VARIANTS`)."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(f"unknown plant variant {name!r}; known: {', '.join(VARIANTS)}") from None


def table(variant: str = MODEL_IDENTIFIER) -> tuple[Variable, ...]:
    """The variable table of a variant: :data:`VARIABLES` with the variant's start values."""
    overrides = dict(plant_variant(variant).start_values)
    if not overrides:
        return VARIABLES
    bad = [n for n in overrides if n not in BY_NAME or BY_NAME[n].causality != "parameter"]
    if bad:
        raise ValueError(f"variant {variant}: {bad} are not parameters of the variable table")
    return tuple(replace(v, start=overrides[v.name]) if v.name in overrides else v for v in VARIABLES)


def variables_of(type_: str, variant: str = MODEL_IDENTIFIER) -> list[Variable]:
    return [v for v in table(variant) if v.type == type_]


def guid(variant: str = MODEL_IDENTIFIER) -> str:
    """A GUID derived from the table, so a binary and a modelDescription.xml of one table match."""
    digest = hashlib.sha256(repr([v.__dict__ for v in table(variant)]).encode()).hexdigest()
    return "{%s-%s-%s-%s-%s}" % (digest[:8], digest[8:12], digest[12:16], digest[16:20], digest[20:32])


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
    "s/rad": dict(s=1, rad=-1),
    "1/m": dict(m=-1),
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
        '<fmiModelDescription fmiVersion="2.0" modelName=%s guid=%s'
        % (quoteattr(info.model_identifier), quoteattr(guid(variant))),
        '  description=%s' % quoteattr(info.description),
        '  generationTool="plant_fmu.variables" variableNamingConvention="flat" numberOfEventIndicators="0">',
        '  <CoSimulation modelIdentifier=%s canHandleVariableCommunicationStepSize="true" '
        'canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="false" '
        'canInterpolateInputs="false" maxOutputDerivativeOrder="0" providesDirectionalDerivative="false">'
        % quoteattr(info.model_identifier),
        "    <SourceFiles>",
    ]
    lines += [f'      <File name="{name}"/>' for name in C_SOURCE_FILES]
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
C_SOURCE_FILES = ("arm_geometry.c", "arm_dynamics.c", "muscles.c", "dopri5.c", "model.c", "fmi2_arm6.c",
                  GENERATED_TABLES)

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
        "typedef enum { ARM6_SEGMENT_TRUNK, ARM6_SEGMENT_UPPER, ARM6_SEGMENT_FORE } Arm6Segment;",
        "",
    ]
    for type_ in TYPES:
        group = variables_of(type_, variant)
        out.append(f"#define ARM6_N_{type_.upper()} {len(group)}")
        out += [f"#define {v.c_name} {v.vr}" for v in group]
        out.append("")
    # Per-muscle groups are contiguous: a macro indexes them by muscle.
    for prefix in sorted({v.name.rsplit("_", 1)[0] for v in VARIABLES if v.name.endswith("_0")}):
        first = BY_NAME[f"{prefix}_0"]
        if [BY_NAME[f"{prefix}_{i}"].vr for i in range(N_MUSCLES)] != list(range(first.vr, first.vr + N_MUSCLES)):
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
    out += [
        "",
        "/* Segment carrying each muscle's proximal and distal insertion point. */",
        "extern const Arm6Segment arm6_proximal_segment[ARM6_N_MUSCLES];",
        "extern const Arm6Segment arm6_distal_segment[ARM6_N_MUSCLES];",
        "",
        "#endif",
        "",
    ]
    return "\n".join(out)


def c_tables(variant: str = MODEL_IDENTIFIER) -> str:
    """``arm6_variables.c``: names, start values, kinds and constraints indexed by value reference."""
    out = ["/* Generated by plant_fmu/variables.py: do not edit. */", f'#include "{GENERATED_HEADER}"', ""]
    for type_ in TYPES:
        group = variables_of(type_, variant)
        t = type_.lower()
        ctype = "double" if type_ == "Real" else "int"

        def start(v: Variable) -> str:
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
        out.append(f"const Arm6Segment arm6_{which}_segment[ARM6_N_MUSCLES] = {{")
        out.append("    " + ", ".join(_SEGMENT_ENUM[seg] for seg in segments))
        out.append("};")
    out.append("")
    return "\n".join(out)


def names(prefix: str) -> list[str]:
    """The 6 per-muscle names ``prefix_0`` .. ``prefix_5``."""
    return [f"{prefix}_{i}" for i in range(N_MUSCLES)]
