"""The brain as a pythonfmu Co-Simulation slave: ``BrainSlave`` drives the installed
``brain.Network`` with the master's exchange semantics (``cosim.core.loop``).

An exported FMU holds only a generated script (a subclass naming the export's configuration and
seed, under a module name unique to that export) and this class does all the work, so the
network's numba kernels stay compiled and cached in the installed package (a kernel compiled
with ``cache=True`` inside the FMU's script breaks instantiation) and every piece of state lives
on the instance (several instances, of one FMU or of several, coexist in one process).

Variables (FMI names):

* inputs ``Ib_0..5``, ``Ia_0..5``, ``II_0..5``: the 18 afferents the plant output at t_k;
* inputs ``S_P_0..5``: the S_P target pattern (a change takes effect at the next step);
* outputs ``alpha_0..5``: the α motoneuron activity the plant holds over the next exchange; in
  initialisation mode and before the first step it is the α units' initial activity
  (``cosim.core.loop.initial_alpha``), which is what the plant holds over [0, h);
* parameters ``config`` (String), ``seed`` (Integer), ``gain`` (the slope multiplier k of M and
  S_A), ``afferent_delay`` and ``motor_delay`` (the paper's transmission delays, s), ``noise``
  (exploration noise on/off, tunable); calculated parameters ``block_dt`` (h, s) and
  ``brain_afferent_delay``, ``brain_motor_delay``: the part of each delay the brain applies
  itself, ``delay - h/2`` (``cosim.core.loop.exchange_hold_compensation``), the exchange's
  sample-and-hold supplying the other h/2 on average, exactly as our master does.

Each ``fmi2DoStep`` advances one block of h (``Network.block_dt``): the passed step size must
equal h to within 1 ns (an integer-nanosecond master such as libcosim passes t_{k+1} - t_k in
floating point, never exactly 0.01), and the brain ignores the time it is passed, as our master's
brain does. The network is built when first needed (the first read of α, the end of
initialisation or the first step), from the parameters as they are then.
"""
from __future__ import annotations

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from ..core.loop import CoSimulationError, brain_exchange, exchange_hold_compensation, initial_alpha
from ..core.portmap import AFFERENT_NAMES, INPUT_NAMES
from .exporter import SP_NAMES

_STEP_TOLERANCE = 1e-9
"""How far (s) a passed step size may be from h: libcosim's t_{k+1} - t_k differs by ulps."""


class BrainSlave(Fmi2Slave):
    """The brain network of one configuration and seed as an FMI 2.0 Co-Simulation slave.

    A generated subclass sets ``export``: the defaults of the parameters (``config``, ``seed``,
    ``gain``, ``afferent_delay``, ``motor_delay``) and ``sp_start`` (the start values of the S_P
    inputs), recorded when the FMU was exported.
    """

    export: dict = {}
    author = "cosim export-brain"
    description = ("Firing-rate brain network of Verduzco-Flores & De Schutter (2022): 18 afferents in, "
                   "6 alpha motoneuron activities out, one 10 ms block per step")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        export = self.export
        self.config = str(export.get("config", "spinal"))
        self.seed = int(export.get("seed", 1))
        self.gain = float(export.get("gain", 1.0))
        self.afferent_delay = float(export.get("afferent_delay", 0.02))
        self.motor_delay = float(export.get("motor_delay", 0.02))
        self.block_dt = float(export.get("block_dt", 0.01))
        self.noise = True
        self._afferents = np.zeros(len(AFFERENT_NAMES))
        self._sp = np.array(export.get("sp_start", [0.0] * 6), dtype=float)
        self._sp_applied: np.ndarray | None = None
        self._noise_applied = True      # a new network's noise is on
        self._net = None
        self._alpha = np.zeros(len(INPUT_NAMES))
        self._steps = 0

        fixed, tunable = Fmi2Variability.fixed, Fmi2Variability.tunable
        parameter = Fmi2Causality.parameter
        for kind, name, text in (
                (String, "config", "brain configuration: name or TOML path"),
                (Integer, "seed", "seed of everything random in the network"),
                (Real, "gain", "slope multiplier k of M and S_A (Network.set_gain)"),
                (Real, "afferent_delay", "afferent -> A transmission delay (s), hold included"),
                (Real, "motor_delay", "alpha -> muscle transmission delay (s), hold included")):
            self.register_variable(kind(name, causality=parameter, variability=fixed, description=text,
                                        setter=self._parameter_setter(name)))
        self.register_variable(Boolean("noise", causality=parameter, variability=tunable,
                                       description="exploration noise on"))
        calculated = Fmi2Causality.calculatedParameter
        for name, text, getter in (
                ("block_dt", "exchange interval h (s): the one step size accepted", lambda: self.block_dt),
                ("brain_afferent_delay", "afferent delay the brain applies: afferent_delay - h/2",
                 lambda: exchange_hold_compensation(self.afferent_delay, self.block_dt)),
                ("brain_motor_delay", "motor delay the brain applies: motor_delay - h/2",
                 lambda: exchange_hold_compensation(self.motor_delay, self.block_dt))):
            self.register_variable(Real(name, causality=calculated, variability=fixed,
                                        initial=Fmi2Initial.calculated, description=text, getter=getter))
        for i, name in enumerate(AFFERENT_NAMES):
            self.register_variable(Real(name, causality=Fmi2Causality.input, description="afferent at t_k",
                                        getter=_item(self._afferents, i), setter=_put(self._afferents, i)))
        for i, name in enumerate(SP_NAMES):
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        description="S_P target pattern (a change applies at the next step)",
                                        getter=_item(self._sp, i), setter=_put(self._sp, i)))
        for i, name in enumerate(INPUT_NAMES):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        description="alpha motoneuron activity held over the next exchange",
                                        getter=self._alpha_getter(i)))

    # --- the network ---------------------------------------------------------------------------
    def _parameter_setter(self, name: str):
        """Set a fixed parameter; before the first step it discards a network built from the old
        values (a master may read α in initialisation mode before it sets every start value)."""
        def setter(value):
            if self._steps:
                raise CoSimulationError(f"{name} is a fixed parameter: it cannot change after the first step")
            setattr(self, name, value)
            self._net = None
        return setter

    def _alpha_getter(self, i: int):
        def getter():
            if self._net is None:
                self._build()
            return self._alpha[i]
        return getter

    def _build(self) -> None:
        """The trial's network (``cosim.core.trial_setup``: ``loop_config``, ``trial_network``)
        from the parameters; α starts at the α units' initial activity."""
        from brain import load_config
        from brain.config import with_overrides

        from ..core.trial_setup import loop_config, trial_network

        cfg = load_config(self.config)
        delays = cfg["delays"]
        changed = {key: value for key, value in (("delays__afferent", self.afferent_delay),
                                                 ("delays__motor", self.motor_delay))
                   if value != delays[key.split("__")[1]]}
        if changed:
            cfg = with_overrides(cfg, **changed)
        net = trial_network(loop_config(cfg), self.seed, gain=self.gain)
        self.block_dt = net.block_dt
        self._alpha[:] = initial_alpha(net)
        self._net = net

    # --- FMI -----------------------------------------------------------------------------------
    def exit_initialization_mode(self):
        if self._net is None:
            self._build()

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._net is None:
            self._build()
        net = self._net
        if abs(step_size - self.block_dt) > _STEP_TOLERANCE:
            self.log(f"the brain advances in blocks of h = {self.block_dt} s; a step of {step_size!r} s "
                     "cannot be taken (set the master's step size to h)", Fmi2Status.error)
            return False
        try:
            if bool(self.noise) != self._noise_applied:
                net.set_noise(bool(self.noise))
                self._noise_applied = bool(self.noise)
            if self._sp_applied is None or not np.array_equal(self._sp, self._sp_applied):
                net.set_sp_target(self._sp)      # as the master does before a presentation's first block
                self._sp_applied = self._sp.copy()
            alpha_next = brain_exchange(net, self._afferents, self._steps * self.block_dt)
        except (CoSimulationError, ValueError) as error:
            self.log(str(error), Fmi2Status.error)
            return False
        self._alpha[:] = alpha_next
        self._steps += 1
        return True


def _item(values: np.ndarray, i: int):
    return lambda: float(values[i])


def _put(values: np.ndarray, i: int):
    def setter(value):
        values[i] = value
    return setter
