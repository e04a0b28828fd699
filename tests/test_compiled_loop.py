"""The compiled exchange loop (issue 15 §1) against an independent oracle: a plain per-block loop
written here, with the FMU driven through fmpy's ctypes bindings and the port map's scale and
offset applied with numpy, recorded row by row (RunWriter.append_block). Every data set of the
two run files must be identical bit for bit (float64 storage), for two configurations and seeds
and for the third-party arm26 FMU through a port map with scales and offsets and unmapped outputs.
"""
from __future__ import annotations

import ctypes
import math

import h5py
import numpy as np
import pytest

from brain import Network, load_config
from cosim.core.loop import CHUNK_BLOCKS, ClosedLoop, CoSimulationError
from cosim.core.plant import Plant
from cosim.core.portmap import PORTMAP_DIR, RECORDED_OUTPUT_NAMES
from cosim.core.record import RunWriter
from cosim.core.trial_setup import START_POSE, loop_config
from plant_fmu.build import ensure_fmu, variant_fmu_path

_DOUBLES = ctypes.POINTER(ctypes.c_double)
LENGTHS = (137, CHUNK_BLOCKS, 1, 263, 59)  # exchanges per presentation


class ReferencePlant:
    """The plant side of the oracle: FMI calls through fmpy's ctypes functions, the map in numpy."""

    def __init__(self, plant: Plant):
        self.plant, self.dll, self.c = plant, plant._dll, plant._fmu.component
        refs = {v.name: v.valueReference for v in plant.model_description.modelVariables}
        pm = plant.port_map

        def channel(signals):
            vr = (ctypes.c_uint * max(1, len(signals)))(*[refs[s.variable] for s in signals])
            identity = all(s.scale == 1.0 and s.offset == 0.0 for s in signals)
            scale = None if identity else np.array([s.scale for s in signals], dtype=float)
            offset = None if identity else np.array([s.offset for s in signals], dtype=float)
            return vr, len(signals), scale, offset

        self.inputs, self.afferents, self.kinematics = channel(pm.inputs), channel(pm.afferents), channel(pm.kinematics)
        self.columns = [RECORDED_OUTPUT_NAMES.index(s.name) for s in pm.kinematics]
        self.t = 0.0

    def _get(self, channel) -> np.ndarray:
        vr, n, scale, offset = channel
        values = np.zeros(n)
        assert self.dll.fmi2GetReal(self.c, vr, n, values.ctypes.data_as(_DOUBLES)) <= 1
        if scale is not None:
            values = values * scale + offset
        return values

    def exchange(self, alpha, h) -> np.ndarray:
        vr, n, scale, offset = self.inputs
        u = np.array(alpha, dtype=float)
        if scale is not None:
            u = u * scale + offset
        assert self.dll.fmi2SetReal(self.c, vr, n, u.ctypes.data_as(_DOUBLES)) <= 1
        assert self.dll.fmi2DoStep(self.c, self.t, h, 1) <= 1
        self.t += h
        afferents = self._get(self.afferents)
        assert np.all(np.isfinite(afferents))
        return afferents

    def record(self) -> np.ndarray:
        row = np.full(len(RECORDED_OUTPUT_NAMES), np.nan)
        row[self.columns] = self._get(self.kinematics)
        return row


def _writer(path, net, plant):
    return RunWriter(path, meta={}, unit_names=list(net.unit_names),
                     weight_names=[f"w{i}" for i in range(net.plastic_weights.size)],
                     plant_signal_names=list(plant.RECORDED_OUTPUT_NAMES), dtype="float64",
                     chunk_rows=64, sample_every=2, weights_every=10)


def _segments(net, rng):
    """Presentations of odd lengths (compiled calls cut at noise batches and CHUNK_BLOCKS), the
    noise switched off for the last ones."""
    sp_units = net.populations["S_P"].size
    return [(n, rng.uniform(0.1, 0.9, sp_units), tuple(rng.uniform(-0.2, 0.2, 2)), k >= 3)
            for k, n in enumerate(LENGTHS)]


def _trial(fmu, port_map, config, seed, path, *, compiled):
    cfg = loop_config(load_config(config))
    plant = Plant(fmu, port_map, start_pose=START_POSE, parameters=cfg.values.get("plant", {}))
    net = Network(cfg, seed=seed)
    rng = np.random.default_rng(seed)
    writer = _writer(path, net, plant)
    h = net.block_dt
    if compiled:
        loop = ClosedLoop(plant, net, writer)
    else:
        ref = ReferencePlant(plant)
        alpha = np.array(net.activities[net.populations["alpha"]])
        afferents = ref._get(ref.afferents)
        blocks = 0
    for n, sp, target, quiet in _segments(net, rng):
        net.set_noise(not quiet)
        net.set_sp_target(sp)
        if compiled:
            loop.run(n, target_xy=target, sp=sp)
            continue
        for _ in range(n):
            alpha_next = net.step_block(afferents)
            afferents = ref.exchange(alpha, h)
            alpha = alpha_next
            blocks += 1
            writer.append_block(blocks * h, net.activities, net.plastic_weights, ref.record(),
                                np.asarray(target), sp)
    writer.close()
    state = net.get_state()["floats"], plant.time if compiled else ref.t, plant.record()
    plant.close()
    return state


def _scaled_arm26_map(tmp_path):
    """arm26's own map (per-muscle alpha scales) plus afferent and hand scales and offsets, and
    no muscle velocities or tensions (NaN columns)."""
    text = (PORTMAP_DIR / "arm26.toml").read_text()
    text = text.replace('Ia = ["Ia_0", "Ia_1", "Ia_2", "Ia_3", "Ia_4", "Ia_5"]',
                        'Ia = { variables = ["Ia_0", "Ia_1", "Ia_2", "Ia_3", "Ia_4", "Ia_5"], scale = 1.5, '
                        'offset = [0.0, 0.01, 0.02, 0.03, 0.04, 0.05] }')
    text = text.replace('hand_x = "hand_x"', 'hand_x = { variable = "hand_x", scale = 100.0, offset = -1.0 }')
    lines = [line for line in text.splitlines() if not line.startswith(("velocity =", "tension ="))]
    path = tmp_path / "arm26_scaled.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("plant_name, config, seed", [
    ("arm6", "spinal", 1), ("arm6", "cortical", 7), ("arm26", "mixed", 3)])
def test_compiled_loop_records_what_a_plain_loop_records(tmp_path, plant_name, config, seed):
    fmu = ensure_fmu() if plant_name == "arm6" else ensure_fmu(variant_fmu_path("arm26"))
    port_map = None if plant_name == "arm6" else _scaled_arm26_map(tmp_path)
    ours = _trial(fmu, port_map, config, seed, tmp_path / "compiled.h5", compiled=True)
    reference = _trial(fmu, port_map, config, seed, tmp_path / "reference.h5", compiled=False)
    np.testing.assert_array_equal(ours[0], reference[0])        # the brain's whole state
    assert ours[1] == reference[1]                              # the plant's time
    np.testing.assert_array_equal(ours[2], reference[2])
    with h5py.File(tmp_path / "compiled.h5") as a, h5py.File(tmp_path / "reference.h5") as b:
        names = [n for n in b if isinstance(b[n], h5py.Dataset)]
        assert sorted(names) == sorted(n for n in a if isinstance(a[n], h5py.Dataset))
        for name in names:
            x, y = a[name][()], b[name][()]
            assert x.dtype == y.dtype and x.shape == y.shape, name
            if x.dtype.kind == "f":
                x, y = x.view(np.uint64), y.view(np.uint64)    # bit for bit, NaN included
            np.testing.assert_array_equal(x, y, err_msg=name)
        assert a["t"].shape[0] == math.ceil(sum(LENGTHS) / 2)
        if plant_name == "arm26":
            assert np.isnan(a["plant"][:, RECORDED_OUTPUT_NAMES.index("velocity_0")]).all()


def test_non_finite_brain_output_stops_the_loop_at_its_exchange():
    cfg = loop_config(load_config("spinal"))
    with Plant(start_pose=START_POSE, parameters=cfg.values.get("plant", {})) as plant:
        net = Network(cfg, seed=1)
        loop = ClosedLoop(plant, net)
        loop.run(150)
        net.set_sp_target(np.full(net.populations["S_P"].size, 0.5))
        alpha = net.populations["alpha"]
        net._beta[alpha] = np.nan  # the α units' slope: their activity is NaN from now on
        # the α returned after a block is 15 ms old (delays.motor): the second one is NaN
        with pytest.raises(CoSimulationError, match=r"non-finite motoneuron output \[nan.* at t = 1\.510 s"):
            loop.run(10)
        assert loop.blocks == 151 and plant.time == pytest.approx(1.51)
