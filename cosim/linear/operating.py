"""The operating point of the closed loop: the arm at rest at a pose with S_P = S_A's pattern
there, noise off, plasticity frozen (``learning_rate_scale = 0``), slopes at a multiplier k.

Finding it. The equilibrium is where the co-simulation comes to rest. Above the oscillation
onset the loop never does, so the search runs the loop with *virtual damping*: the plant
receives α + c · dl/dt (each muscle's lengthening velocity, a stretch-reflex-like term). At rest
every velocity is zero, so the damped and the undamped loop share their equilibria exactly (the
same numbers to the last digit where both settle); the damping only makes the unstable ones
reachable. The linearisation (``cosim.linear.analysis``) is of the undamped loop.

ACT and adaptation. The linear model holds ACT and I_adapt frozen; in the nonlinear loop ACT's
outputs are cut for the same reason (:func:`cut_act_outputs`): after training, ACT (above its
0.8 trigger at rest) otherwise keeps re-triggering adaptation of the spinal interneurons, a
relaxation oscillation of a few tenths of a hertz that no linearisation about an equilibrium
describes.

Returning to it. Plant identification perturbs the FMU from the operating point many times.
With ``canGetAndSetFMUstate`` the saved FMU state is restored (``Plant.get_state``/``set_state``);
without it a fresh instance replays every input the plant received since its initialisation
(the FMU is deterministic, so the replay reaches the same state).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from brain import Network, load_config

from ..core.loop import ClosedLoop
from ..core.plant import Plant
from ..core.portmap import config_port_map
from ..core.protocols import Presentation, build_schedule, load_protocol
from ..core.trial_setup import START_POSE, loop_config, target_patterns
from .brain_model import LinearisationError

DAMPING_STEPS = (10.0, 30.0, 100.0)
"""Virtual damping gains c (α per m/s of muscle lengthening) tried in turn."""

KNOBS = {"both": "M and S_A", "m": "M", "sa": "S_A"}
"""Which slopes the multiplier k scales (name → the slopes): M and S_A (the paper's gain knob),
M alone, S_A alone."""


def slope_scales(multiplier: float, knob: str = "both") -> tuple[float, float]:
    """``(m_slope_scale, sa_slope_scale)`` for ``Network.set_gain`` when the multiplier k
    scales the slopes named by ``knob`` (one of :data:`KNOBS`)."""
    if knob not in KNOBS:
        raise ValueError(f"unknown slope knob {knob!r}; known: {', '.join(KNOBS)}")
    k = float(multiplier)
    return (k if knob in ("both", "m") else 1.0, k if knob in ("both", "sa") else 1.0)


class OperatingPointError(LinearisationError):
    """The closed loop does not come to rest where asked (the message gives the residual motion)."""


class LoopPlant:
    """A plant as the master sees it, plus what linearisation needs: every input it received
    (for reset-and-replay), marks to return to, and optional virtual damping.

    ``Plant(fmu_path, port_map, start_pose=..., parameters=...)`` is re-created from the same
    arguments when the FMU cannot save its state. ``force_replay`` uses replay even when it can.
    """

    def __init__(self, fmu_path=None, port_map=None, *, start_pose=START_POSE, parameters=None,
                 force_replay: bool = False):
        self._args = dict(fmu_path=fmu_path, port_map=port_map, start_pose=start_pose,
                          parameters=dict(parameters or {}))
        self.plant = Plant(**self._args)
        self.RECORDED_OUTPUT_NAMES = self.plant.RECORDED_OUTPUT_NAMES
        self.can_save = bool(self.plant.capabilities.can_get_and_set_state) and not force_replay
        self.inputs: list[np.ndarray] = []
        self.steps: list[float] = []
        self._damping = 0.0

    # --- the master's interface (cosim.core.loop.ClosedLoop)
    def afferents(self):
        return self.plant.afferents()

    def record(self, out=None):
        return self.plant.record(out)

    @property
    def damping(self) -> float:
        """Virtual damping gain: ClosedLoop sends max(α + damping · muscle velocities, 0) to the plant."""
        return self._damping

    @damping.setter
    def damping(self, gain: float) -> None:
        if gain and not np.all(np.isfinite(self.plant.record()[12:18])):
            raise OperatingPointError("virtual damping needs the muscle velocities, which the "
                                      "plant's port map does not provide")
        self._damping = float(gain)

    def log_inputs(self, rows, h):
        """The α rows the loop sent to the plant, one per exchange of ``h`` s (kept for replay)."""
        self.inputs.extend(np.array(rows, dtype=float))
        self.steps.extend([h] * len(rows))

    # --- returning to a point
    def mark(self):
        """A point to return to: the inputs received so far (their list is copied: marks taken
        on different branches, such as the operating points of several multipliers found from
        one start, each keep their own history) and, when the FMU can, its saved state."""
        return (list(self.inputs), list(self.steps),
                self.plant.get_state() if self.can_save else None)

    def restore(self, mark) -> None:
        """Bring the plant back to ``mark`` (restoring its state, or by reset and replay)."""
        inputs, steps, state = mark
        self.inputs, self.steps = list(inputs), list(steps)
        if state is not None:
            self.plant.set_state(state)
            return
        self.plant.close()
        self.plant = Plant(**self._args)
        for alpha, h in zip(self.inputs, self.steps):
            self.plant.exchange(alpha, h)

    @property
    def method(self) -> str:
        return "state save (fmi2GetFMUstate)" if self.can_save else "reset and replay"

    def close(self) -> None:
        self.plant.close()


@dataclass
class LoopState:
    """A brain and a plant that can be put back to a given point (the start of every search)."""
    net: Network
    plant: LoopPlant
    brain_state: dict = field(repr=False)
    plant_mark: tuple = field(repr=False)

    def restore(self) -> None:
        self.net.set_state(self.brain_state)
        self.plant.restore(self.plant_mark)


def new_loop(config="static", seed: int = 1, *, pose=None, plant_path=None, port_map=None,
             force_replay: bool = False) -> LoopState:
    """A fresh brain (``loop_config``: the exchange-hold delay compensation of ``cosim.core.loop``)
    and plant at rest at ``pose`` (joint angles; default the start pose)."""
    cfg = loop_config(load_config(config))
    port_map = config_port_map(cfg, port_map, plant_path)
    plant = LoopPlant(plant_path, port_map, start_pose=START_POSE if pose is None else tuple(pose),
                      parameters=cfg.values.get("plant", {}), force_replay=force_replay)
    net = Network(cfg, seed=seed)
    return LoopState(net, plant, net.get_state(), plant.mark())


def train(state: LoopState, seed: int = 1, **protocol_overrides) -> LoopState:
    """Run the paper's training phase (``models/protocols/paper.toml``; overrides as in
    ``load_protocol``) from ``state``; return the state at its end (noise and learning on)."""
    protocol = load_protocol(**protocol_overrides)
    net, plant = state.net, state.plant
    rng = np.random.default_rng([seed, 0x7A46E7])      # the protocol stream of cosim run
    schedule = [p for p in build_schedule(protocol, rng, plant.plant.require_link_lengths())
                if p.phase == "train"]
    patterns = target_patterns(net, schedule, plant.plant, plant._args["parameters"])
    loop = ClosedLoop(plant, net)
    for pres in schedule:
        net.set_sp_target(patterns[pres.target_xy])
        loop.run(round(pres.duration_s / net.block_dt))
    return LoopState(net, plant, net.get_state(), plant.mark())


def cut_act_outputs(net) -> int:
    """Set every weight leaving ACT to 0 (what the ``act`` ablation builds), so no adaptation is
    triggered (eq:decay) while the loop is held: the linear model holds ACT and I_adapt frozen,
    and their relaxation oscillations (seconds long, thresholded) are outside it. Returns the
    number of synapses cut."""
    table = net.synapse_table()
    act = set(net.unit_names[i] for i in net.populations.get("ACT", ()))
    pairs = [(p, q) for p, q in zip(table["pre"], table["post"]) if p in act and q not in act]
    if pairs:
        net.set_weights([p for p, _ in pairs], [q for _, q in pairs], [0.0] * len(pairs))
    return len(pairs)


def prepare_hold(start: LoopState, multiplier: float, target_xy, knob: str = "both") -> np.ndarray:
    """Restore ``start``; noise off, plasticity frozen, ACT's outputs cut, the ``knob``'s slopes
    × multiplier (:func:`slope_scales`), S_P = the resting S_A pattern at ``target_xy``. Returns
    that pattern."""
    start.restore()
    net, plant = start.net, start.plant
    net.set_noise(False)
    net.learning_rate_scale = 0.0
    cut_act_outputs(net)
    net.set_gain(*slope_scales(multiplier, knob))
    sp = target_patterns(net, [Presentation(0, "target", 1.0, tuple(target_xy), 0)],
                         plant.plant, plant._args["parameters"])[tuple(target_xy)]
    net.set_sp_target(sp)
    return sp


@dataclass
class OperatingPoint:
    """The closed loop at rest (see the module docstring).

    ``alpha``: the motor command the plant holds; ``afferents``: y* at the exchange instants;
    ``hand``: hand position; ``damping``: the virtual damping gain the search needed;
    ``residual``: peak-to-peak change of α over the last second of the search.
    """
    net: Network
    plant: LoopPlant
    mark: tuple = field(repr=False)
    multiplier: float
    knob: str
    target_xy: tuple
    pose: tuple
    alpha: np.ndarray
    afferents: np.ndarray
    hand: np.ndarray
    damping: float
    settle_s: float
    residual: float
    brain_state: dict = field(default=None, repr=False)

    def restore(self) -> None:
        """Put brain and plant back to this operating point (the network object is shared by
        every operating point found from the same start)."""
        self.net.set_state(self.brain_state)
        self.plant.restore(self.mark)


def operating_point(start: LoopState, multiplier: float = 1.0, *, target_xy=(0.3, 0.3),
                    knob: str = "both", max_settle_s: float = 600.0, tol: float = 1e-6,
                    creep_tol: float = 1e-4, stall_window_s: int = 30,
                    stall_ratio: float = 0.8) -> OperatingPoint:
    """Bring the loop from ``start`` to rest with S_P = the resting S_A pattern at ``target_xy``
    and the slopes of ``knob`` (default M and S_A) multiplied by ``multiplier``
    (``Network.set_gain``), noise off, plasticity frozen, ACT's outputs cut (:func:`prepare_hold`).

    Settled: α changes by less than ``tol`` (peak to peak) over one second. Tries the damping
    gains of ``DAMPING_STEPS`` in turn from ``start``. An untrained network has a slow creep
    mode (time constant ~50 s: nothing yet stiffens the arm), so settling may take minutes of
    simulated time (~0.4 s of wall per 100 s); a damping gain is abandoned early when the
    residual's peak over the last 10 s did not shrink below ``stall_ratio`` of its peak over the
    10 s ``stall_window_s`` earlier (a sustained or growing oscillation). A loop that stalls or
    runs out of time with α moving by less than ``creep_tol`` per second is accepted where it is
    (``residual`` says by how much it still moves): the untrained networks creep towards a pose
    of their own over minutes (the cortical one by 10 cm in 10 min), and their fast modes, which
    decide the oscillation onset, are the same along that slow path to first order (the
    identification pulses are 10⁻³). Raises OperatingPointError if no damping gain gets there
    within ``max_settle_s``.
    """
    net, plant = start.net, start.plant
    pose = plant.plant.inverse_kinematics(*target_xy)
    last = math.inf
    for damping in DAMPING_STEPS:
        prepare_hold(start, multiplier, target_xy, knob)
        plant.damping = damping
        loop = ClosedLoop(plant, net)
        per_second = round(1.0 / net.block_dt)
        history = []
        for second in range(1, int(max_settle_s) + 1):
            first = len(plant.inputs)
            loop.run(per_second)
            recent = np.array(plant.inputs[first:])
            last = float(np.max(np.ptp(recent, axis=0)))
            history.append(last)
            if last < tol:
                break
            if second >= stall_window_s + 10 and (max(history[-10:]) > stall_ratio
                                                   * max(history[-10 - stall_window_s:-stall_window_s])):
                break
        plant.damping = 0.0
        if last < max(tol, creep_tol):
            return OperatingPoint(
                net=net, plant=plant, mark=plant.mark(), multiplier=float(multiplier),
                knob=knob, target_xy=tuple(target_xy), pose=tuple(pose), alpha=recent[-1].copy(),
                afferents=plant.afferents(), hand=plant.record()[0:2].copy(), damping=damping,
                settle_s=float(second), residual=last, brain_state=net.get_state())
    raise OperatingPointError(
        f"the closed loop at slope multiplier {multiplier:g} does not come to rest at "
        f"{tuple(target_xy)} within {max_settle_s:g} s even with virtual damping "
        f"c = {DAMPING_STEPS[-1]:g} (alpha still moves by {last:.3g}); try a lower multiplier")
