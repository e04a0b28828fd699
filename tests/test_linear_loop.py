"""cosim.linear on the real loop: plant identification against the FMU's finite differences,
the lifted brain against the nonlinear brain, and the closed-loop sign convention."""
import warnings

import numpy as np
import pytest

from brain import Network, load_config
from cosim.experiment import START_POSE, loop_config
from cosim.linear.analysis import loop_model
from cosim.linear.brain_model import linearise_brain
from cosim.linear.margins import markov_parameters
from cosim.linear.operating import new_loop, operating_point
from cosim.linear.plant_id import finite_difference_check, identify_plant
from cosim.plant import rest_afferents

# the static network at the center; multiplier 0.6 is well below its onset (~0.87)
STABLE_K = 0.6


@pytest.fixture(scope="module")
def start():
    state = new_loop("static", 1)
    yield state
    state.plant.close()


@pytest.fixture(scope="module")
def op(start):
    return operating_point(start, STABLE_K)


@pytest.fixture(scope="module")
def plant_model(op):
    return identify_plant(op)


def test_identified_plant_matches_finite_differences_of_the_fmu(op, plant_model):
    # ERA reproduces the measured pulse responses; at ε = 1e-3 the second-order residual
    # (y₊ + y₋ − 2y₀) stays below 0.1 % of the response, so the plant is linear there
    assert plant_model.realization_error < 1e-4
    assert plant_model.nonlinearity < 1e-3
    # a different experiment (a step of all six inputs at once) agrees with the model to the
    # finite difference's own O(ε²) accuracy
    assert finite_difference_check(op, plant_model) < 1e-4
    # the identification left the plant at the operating point
    assert np.allclose(op.plant.plant.afferents(), op.afferents, rtol=0, atol=1e-12)


def test_reset_and_replay_gives_the_state_save_model():
    """Without fmi2GetFMUstate the plant is re-created and its inputs replayed: same model."""
    replay = new_loop("static", 1, force_replay=True)
    try:
        op_replay = operating_point(replay, STABLE_K, max_settle_s=5.0, tol=1.0)
        assert replay.plant.method == "reset and replay"
        saved = new_loop("static", 1)
        try:
            op_saved = operating_point(saved, STABLE_K, max_settle_s=5.0, tol=1.0)
            a = identify_plant(op_replay, steps=60).markov
            b = identify_plant(op_saved, steps=60).markov
        finally:
            saved.plant.close()
    finally:
        replay.plant.close()
    assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b))


def test_virtual_damping_keeps_the_equilibrium(start):
    """Where the undamped loop settles too, it settles at the same point."""
    from cosim.linear import operating

    damped = operating_point(start, STABLE_K, tol=1e-10)
    saved = operating.DAMPING_STEPS
    operating.DAMPING_STEPS = (0.0,)
    try:
        undamped = operating_point(start, STABLE_K, tol=1e-10)
    finally:
        operating.DAMPING_STEPS = saved
    # both settled to 1e-10 per second; the slowest closed-loop mode (0.995 per 10 ms) leaves
    # them within ~1e-9 of the equilibrium
    assert np.max(np.abs(undamped.alpha - damped.alpha)) < 1e-8
    assert np.max(np.abs(undamped.afferents - damped.afferents)) < 1e-7


def test_lifted_brain_matches_the_nonlinear_brain_step_response():
    """The brain alone with the plant held at rest at the start pose; a small afferent step
    (±ε, central difference) against the lifted model's step response over 1 s."""
    afferents = rest_afferents(START_POSE)
    net = Network(loop_config(load_config("static")), seed=1)
    net.set_noise(False)
    net.learning_rate_scale = 0.0
    net.set_sp_target(net.sp_pattern_from_II(afferents[12:18]))
    for _ in range(300):
        net.step_block(afferents)
    model = linearise_brain(net, afferents)
    assert model.steady_residual < 1e-6
    state = net.get_state()
    step = np.random.default_rng(0).standard_normal(18) * afferents.std()
    eps = 1e-4
    runs = []
    for sign in (1.0, -1.0):
        net.set_state(state)
        runs.append(np.array([net.step_block(afferents + sign * eps * step) for _ in range(100)]))
    nonlinear = (runs[0] - runs[1]) / (2 * eps)
    linear = np.cumsum(np.einsum("pmk,m->kp", model.markov[:, :, :100], step), axis=0)
    # exact delays and substeps: only the O(ε²) terms of the central difference remain
    assert np.max(np.abs(linear - nonlinear)) < 1e-5 * np.max(np.abs(nonlinear))
    # and the ERA reduction keeps the Markov parameters
    assert model.reduction_error < 1e-6
    reduced = markov_parameters(model.reduced, 100)
    assert np.max(np.abs(reduced - model.markov[:, :, :101])) < 1e-6 * np.max(np.abs(model.markov))


def test_sign_convention_stable_below_and_unstable_above_the_onset(start, op, plant_model):
    """The co-simulation settles at multiplier 0.6 and oscillates at 1.2 (benchmarks/
    validate_linear.py): the closed-loop poles of L = −z⁻¹BP must say the same."""
    warnings.simplefilter("ignore", UserWarning)
    low = loop_model(op, plant_model=plant_model)
    assert low.spectral_radius < 1.0
    high = loop_model(operating_point(start, 1.2), steps=200)
    assert high.spectral_radius > 1.0
    # the unstable pair oscillates near the simulated 0.6 Hz, not at DC or Nyquist
    assert 0.3 < high.critical_frequency_hz < 1.2
