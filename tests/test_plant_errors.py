"""Bad input gives fmi2Error with a logged message naming the variable; never a crash or a hang."""
from __future__ import annotations

import ctypes
import math
import struct
import time

import numpy as np
import pytest

from cosim.core.plant import Plant, PlantError
from plant_fmu import memcheck
from plant_fmu.build import variant_fmu_path


@pytest.mark.parametrize("value, word", [(math.nan, "NaN"), (math.inf, "infinity"), (-math.inf, "infinity")])
def test_non_finite_input_is_refused_naming_it(value, word):
    with Plant() as plant:
        plant.exchange(np.zeros(6), 0.01)
        alpha = np.zeros(6)
        alpha[2] = value
        with pytest.raises(PlantError, match=rf"alpha_2 must be finite, got {word}"):
            plant.exchange(alpha, 0.01)
        assert plant.time == pytest.approx(0.01)  # nothing was stepped
        plant.exchange(np.zeros(6), 0.01)  # and the plant still works


@pytest.mark.parametrize("name", ["K_SE", "m_upper", "q_elbow_start", "g_Ia_3", "insertion_dist_x_4"])
def test_non_finite_parameter_is_refused_naming_it(name):
    with pytest.raises(PlantError, match=rf"{name} must be finite, got NaN"):
        Plant(parameters={name: math.nan})


@pytest.mark.parametrize("name, value", [("m_upper", 0.0), ("m_fore", -1.0), ("L_upper", 0.0), ("L_fore", -0.3),
                                         ("rel_tol", 0.0), ("abs_tol", -1e-9), ("tau_Ib", 0.0), ("b_muscle", 0.0)])
def test_non_positive_mass_length_or_tolerance_is_refused(name, value):
    with pytest.raises(PlantError, match=rf"{name} must be positive"):
        Plant(parameters={name: value})


def test_bad_tunable_mass_mid_run_is_refused_and_the_old_value_kept():
    with Plant() as plant:
        plant.exchange(np.zeros(6), 0.01)
        with pytest.raises(PlantError, match="m_fore must be positive"):
            plant.set_parameters(m_fore=-0.5)
        with pytest.raises(PlantError, match="m_upper must be finite"):
            plant.set_parameters(m_upper=math.inf)
        np.testing.assert_array_equal(plant.get("m_upper", "m_fore"), [1.0, 1.0])


def test_fixed_parameter_cannot_change_mid_run():
    with Plant() as plant:
        with pytest.raises(PlantError, match="L_upper is a fixed parameter"):
            plant.set_parameters(L_upper=0.4)
        with pytest.raises(PlantError, match="legacy_forearm_velocity is a fixed parameter"):
            plant.set_parameters(legacy_forearm_velocity=True)


def test_outputs_cannot_be_set():
    with pytest.raises(PlantError, match="hand_x is computed by the FMU"):
        Plant(parameters={"hand_x": 0.1})


def test_unknown_variable_is_named():
    with pytest.raises(PlantError, match="no variable named 'm_hand'"):
        Plant(parameters={"m_hand": 1.0})


def test_start_pose_outside_the_joint_limits_is_refused():
    with pytest.raises(PlantError, match="q_elbow_start = 3 lies outside the joint limits"):
        Plant(start_pose=(0.0, 3.0))


def test_unreachable_tolerance_fails_the_step_quickly():
    with Plant(parameters={"rel_tol": 1e-300, "abs_tol": 1e-300}) as plant:
        start = time.perf_counter()
        with pytest.raises(PlantError, match="tolerance requires a step size below the resolution of time"):
            plant.exchange(np.full(6, 0.3), 0.01)
        assert time.perf_counter() - start < 1.0


def test_too_few_steps_fail_the_step_and_a_saved_state_recovers():
    with Plant(parameters={"max_steps": 3}) as plant:
        plant.exchange(np.full(6, 0.2), 0.001)
        state = plant.get_state()
        before = np.concatenate([plant.record(), plant.afferents()])
        with pytest.raises(PlantError, match="max_steps step attempts were not enough"):
            plant.exchange(np.full(6, 0.5), 1.0)
        # the failed step was rolled back: the outputs still show the last good state
        np.testing.assert_array_equal(np.concatenate([plant.record(), plant.afferents()]), before)
        # after fmi2Error the instance refuses to step until a state is restored
        with pytest.raises(PlantError, match="not allowed in error"):
            plant.exchange(np.zeros(6), 0.01)
        plant.set_state(state)
        plant.exchange(np.zeros(6), 0.001)


def test_non_positive_max_steps_is_refused():
    with pytest.raises(PlantError, match="max_steps must be positive"):
        Plant(parameters={"max_steps": 0})


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan])
def test_bad_communication_step_is_refused(dt):
    with Plant() as plant:
        with pytest.raises(PlantError, match="communicationStepSize must be positive"):
            plant.exchange(np.zeros(6), dt)


def test_do_step_at_a_wrong_time_is_refused():
    with Plant() as plant:
        status = plant._dll.fmi2DoStep(plant._c, ctypes.c_double(1.0), ctypes.c_double(0.01), 1)
        assert status == 3
        assert "differs from the FMU time" in plant._log_tail()


@pytest.mark.parametrize("fmu", ["arm6", "arm26"])
@pytest.mark.parametrize("value, word", [(math.nan, "not finite"), (-1.0, "must be positive")])
def test_a_damaged_serialised_state_is_refused_and_the_plant_keeps_its_own(fmu, value, word):
    # fuzzing found that a state holding NaN (or a negative mass) behind a valid header was
    # accepted and then read back as NaN with fmi2OK; a checkpoint file can be damaged like that
    with Plant(variant_fmu_path(fmu)) as plant:
        plant.exchange(np.full(6, 0.2), 0.01)
        data = bytearray(plant.serialize_state())
        before = np.concatenate([plant.record(), plant.afferents()])
        index = plant.model_description.modelVariables
        m_upper = next(v.valueReference for v in index if v.name == "m_upper")
        offset = _payload_offset(data) + 8 * m_upper
        data[offset:offset + 8] = struct.pack("<d", value)
        with pytest.raises(PlantError, match=rf"damaged state.*m_upper.*{word}"):
            plant.deserialize_state(bytes(data))
        np.testing.assert_array_equal(np.concatenate([plant.record(), plant.afferents()]), before)
        plant.exchange(np.full(6, 0.2), 0.01)


def _payload_offset(data: bytes) -> int:
    """Where the Arm6Model bytes start: after the magic, the GUID with its NUL and the uint64 size."""
    return data.index(b"\0", 10) + 1 + 8


def test_c_driver_runs_natively():
    # the valgrind run itself is `python -m plant_fmu.memcheck` in CI; here the same driver runs
    # without valgrind on fewer cycles, checking its bad-value cases and state round trips
    report = memcheck.run(steps=200, cycles=50, use_valgrind=False)
    assert "200 steps and 50 instantiate/free cycles completed" in report


def test_unreadable_or_missing_fmu_is_a_plant_error_naming_the_file(tmp_path):
    broken = tmp_path / "broken.fmu"
    broken.write_bytes(b"not a zip archive")
    with pytest.raises(PlantError, match="broken.fmu is not a readable FMU"):
        Plant(broken)
    with pytest.raises(PlantError, match="no FMU at .*missing.fmu"):
        Plant(tmp_path / "missing.fmu")


def test_a_closed_plant_refuses_calls_instead_of_crashing():
    plant = Plant()
    plant.close()
    plant.close()  # idempotent
    for call in (lambda: plant.exchange(np.zeros(6), 0.01), plant.record, plant.afferents, plant.kinematics,
                 plant.geometry, plant.get_state, plant.serialize_state):
        with pytest.raises(PlantError, match="closed"):
            call()
