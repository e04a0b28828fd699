"""fmi2GetFMUstate / fmi2SetFMUstate and serialisation reproduce trajectories bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

from cosim.core.plant import Plant, PlantError

RNG = np.random.default_rng(11)
PATTERN = RNG.uniform(0.0, 0.5, size=(60, 6))


def run(plant: Plant, pattern=PATTERN) -> np.ndarray:
    rows = []
    for alpha in pattern:
        plant.exchange(alpha, 0.01)
        rows.append(np.concatenate([plant.afferents(), plant.record()]))
    return np.array(rows)


def test_get_and_set_state_replays_a_trajectory_bit_for_bit():
    with Plant() as plant:
        run(plant, PATTERN[:20])
        state = plant.get_state()
        first = run(plant)
        t_end = plant.time
        plant.set_state(state)
        assert plant.time == state.time
        second = run(plant)
        assert plant.time == t_end
    np.testing.assert_array_equal(first, second)


def test_a_state_survives_a_mass_change_after_it_was_taken():
    with Plant() as plant:
        run(plant, PATTERN[:10])
        state = plant.get_state()
        first = run(plant)
        plant.set_parameters(m_fore=1.2)
        run(plant, PATTERN[:5])
        plant.set_state(state)  # the state holds the parameters too: m_fore is back to 1
        np.testing.assert_array_equal(plant.get("m_fore"), [1.0])
        np.testing.assert_array_equal(run(plant), first)


def test_serialised_state_replays_in_another_instance_bit_for_bit():
    with Plant() as source:
        run(source, PATTERN[:25])
        data = source.serialize_state()
        assert data == source.serialize_state()  # deterministic bytes
        expected = run(source)
    with Plant(start_pose=(0.4, 1.0), parameters={"m_upper": 2.0}) as other:
        other.deserialize_state(data)
        assert other.time == pytest.approx(0.25, abs=1e-12)
        np.testing.assert_array_equal(run(other), expected)


def test_a_state_cannot_be_restored_into_another_plant_object():
    with Plant() as a, Plant() as b:
        state = a.get_state()
        with pytest.raises(PlantError, match="serialize_state"):
            b.set_state(state)


def test_corrupt_serialised_state_is_refused():
    with Plant() as plant:
        data = plant.serialize_state()
        with pytest.raises(PlantError, match="not a serialised arm6 state"):
            plant.deserialize_state(data[:-8])
        with pytest.raises(PlantError, match="another GUID"):
            plant.deserialize_state(data[:10] + b"{" + bytes(len(data) - 11))
        # the plant is unharmed
        plant.exchange(np.zeros(6), 0.01)
