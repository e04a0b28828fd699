"""cosim.linear on the real loop (the static network at the center): plant identification
against the FMU's finite differences, reset-and-replay against state save, virtual damping, the
lifted brain against the nonlinear brain, and the predicted stability and growth rates against
the nonlinear co-simulation on both sides of the onset (k* ≈ 0.87).

One operating point per multiplier is shared by the whole module; the plant is identified over
2 s (200 exchanges) instead of the library's 4 s: at k = 0.6 the closed-loop spectral radius
from 2 s differs from the 4 s one by 3·10⁻⁶, far inside every tolerance below.
"""
import warnings

import numpy as np
import pytest

from cosim.linear import operating
from cosim.linear.analysis import loop_model
from cosim.linear.margins import markov_parameters
from cosim.linear.operating import new_loop, operating_point
from cosim.linear.plant_id import finite_difference_check, identify_plant
from cosim.linear.validation import local_growth

STABLE_K = 0.6        # well below the static network's onset
UNSTABLE_K = 1.2      # well above it
IDENTIFICATION_STEPS = 200


@pytest.fixture(scope="module", autouse=True)
def _quiet_frd_notes():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)     # python-control's FRD interpolation notes
        yield


@pytest.fixture(scope="module")
def start():
    state = new_loop("static", 1)
    yield state
    state.plant.close()


@pytest.fixture(scope="module")
def op(start):
    # settled to 1e-9 per second, so the brain is at a steady state to ~1e-9 (the brain test)
    return operating_point(start, STABLE_K, tol=1e-9)


@pytest.fixture(scope="module")
def plant_model(op):
    return identify_plant(op, steps=IDENTIFICATION_STEPS)


@pytest.fixture(scope="module")
def stable_loop(op, plant_model):
    return loop_model(op, plant_model=plant_model)


@pytest.fixture(scope="module")
def unstable_loop(start):
    return loop_model(operating_point(start, UNSTABLE_K, tol=1e-9), steps=IDENTIFICATION_STEPS)


def test_identified_plant_matches_finite_differences_of_the_fmu(op, plant_model):
    # ERA reproduces the measured pulse responses; at ε = 1e-3 the second-order residual
    # (y₊ + y₋ − 2y₀) stays below 0.1 % of the response, so the plant is linear there
    assert plant_model.realization_error < 1e-4
    assert plant_model.nonlinearity < 1e-3
    # a different experiment (a step of all six inputs at once) agrees with the model to the
    # finite difference's own O(ε²) accuracy (measured 2.8e-6)
    assert finite_difference_check(op, plant_model) < 1e-4
    # the identification left the plant at the operating point
    assert np.allclose(op.plant.plant.afferents(), op.afferents, rtol=0, atol=1e-12)


def test_reset_and_replay_gives_the_state_save_model():
    """Without fmi2GetFMUstate the plant is re-created and its inputs replayed: same model, also
    after a second operating point was found from the same start (each mark keeps its history)."""
    replay = new_loop("static", 1, force_replay=True)
    saved = new_loop("static", 1)
    try:
        assert replay.plant.method == "reset and replay"
        assert saved.plant.method == "state save (fmi2GetFMUstate)"
        ops = {}
        for name, state in (("replay", replay), ("saved", saved)):
            first = operating_point(state, STABLE_K, max_settle_s=5.0, tol=1.0)
            operating_point(state, UNSTABLE_K, max_settle_s=3.0, tol=1.0)   # another branch
            ops[name] = first
        a = identify_plant(ops["replay"], steps=60).markov
        b = identify_plant(ops["saved"], steps=60).markov
    finally:
        saved.plant.close()
        replay.plant.close()
    # the FMU is deterministic: replay reaches the saved state to rounding
    assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b))


def test_virtual_damping_keeps_the_equilibrium(start):
    """Where the undamped loop settles too, it settles at the same point."""
    damped = operating_point(start, STABLE_K, tol=1e-10)
    saved = operating.DAMPING_STEPS
    operating.DAMPING_STEPS = (0.0,)
    try:
        undamped = operating_point(start, STABLE_K, tol=1e-10)
    finally:
        operating.DAMPING_STEPS = saved
    assert damped.damping > 0.0 and undamped.damping == 0.0
    # both settled to 1e-10 per second; the slowest closed-loop mode (0.995 per 10 ms) leaves
    # them within ~1e-9 of the equilibrium
    assert np.max(np.abs(undamped.alpha - damped.alpha)) < 1e-8
    assert np.max(np.abs(undamped.afferents - damped.afferents)) < 1e-7


def test_lifted_brain_matches_the_nonlinear_brain_step_response(op, stable_loop):
    """The brain of the operating point alone, its afferents held at y*: a small afferent step
    (±ε, central difference) against the lifted model's step response over 1 s."""
    model = stable_loop.brain
    assert model.steady_residual < 1e-6
    op.restore()
    net = op.net
    state = net.get_state()
    step = np.random.default_rng(0).standard_normal(18) * op.afferents.std()
    eps = 1e-4
    runs = []
    for sign in (1.0, -1.0):
        net.set_state(state)
        runs.append(np.array([net.step_block(op.afferents + sign * eps * step)
                              for _ in range(100)]))
    op.restore()
    nonlinear = (runs[0] - runs[1]) / (2 * eps)
    linear = np.cumsum(np.einsum("pmk,m->kp", model.markov[:, :, :100], step), axis=0)
    # exact delays and substeps: only the O(ε²) terms of the central difference remain
    assert np.max(np.abs(linear - nonlinear)) < 1e-5 * np.max(np.abs(nonlinear))
    # and the ERA reduction keeps the Markov parameters
    assert model.reduction_error < 1e-6
    reduced = markov_parameters(model.reduced, 100)
    assert np.max(np.abs(reduced - model.markov[:, :, :101])) < 1e-6 * np.max(np.abs(model.markov))


def test_predicted_stability_matches_the_co_simulation(op, stable_loop, unstable_loop):
    """The closed-loop poles of L = −z⁻¹BP (the sign convention) against the nonlinear
    co-simulation: a small disturbance of each equilibrium decays at k = 0.6 and grows at
    k = 1.2, at the rate ln ρ / h and (above the onset) the frequency of the least stable pole."""
    assert stable_loop.spectral_radius < 1.0 < unstable_loop.spectral_radius
    # 1.2: a single complex pair is unstable; a 1e-4 kick stays below 1 mm for 7 s, and fitted
    # over 2-7 s the rate agrees to 0.02 %; 2 % allows for the 2 s identification
    grow = local_growth(unstable_loop.op, seconds=10.0, kick=1e-4)
    assert grow["growth_per_s"] == pytest.approx(unstable_loop.growth_per_s, rel=0.02)
    # the spectral peak of a growing 4 s record is biased by ~1 % (measured 0.737 vs 0.745 Hz)
    assert grow["frequency_hz"] == pytest.approx(unstable_loop.critical_frequency_hz, rel=0.05)
    assert 0.3 < unstable_loop.critical_frequency_hz < 1.2      # neither DC nor Nyquist
    # 0.6: three real poles near 1 (−0.50, −0.60, −0.78 per s); over the 10-27 s before the
    # deviation reaches 1e-12 m the slowest dominates, but the next one's share only decays as
    # e^{−0.1 t}: measured 2.8 % off
    decay = local_growth(op, seconds=30.0)
    assert decay["growth_per_s"] == pytest.approx(stable_loop.growth_per_s, rel=0.1)
    assert decay["growth_per_s"] < 0.0
