"""Unit dynamics, delays and learning rules, on small hand-made networks and on the full one."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from brain import Network, load_config
from brain.spec import ACT, DH, LOG, SIGMOID, SOURCE, NetworkSpec, PopulationSpec, ProjectionSpec, UniformWeights

DATA = np.load(Path(__file__).parent / "data" / "original_open_loop.npz")
CFG = load_config("spinal")
DT = CFG.values["timing"]["substep"]


def _source(name, n=1, init=0.0, **kw):
    return PopulationSpec(name, n, SOURCE, init=(init,) * n, **kw)


def _run(net, n_blocks, per_block=None):
    """Activities of every substep of ``n_blocks`` blocks (rows: substeps, oldest first)."""
    sub = net.built.timing.substeps * net.built.timing.intervals_per_block
    rows = []
    for k in range(n_blocks):
        if per_block is not None:
            per_block(net, k)
        net.step_block(np.zeros(0))
        rows.append(net.recent_activity(sub)[:, :].T)
    return np.vstack(rows)


def test_log_and_sigmoid_units_relax_to_their_steady_state_with_their_time_constant():
    tau_log, tau_sig, drive = 0.010, 0.050, 1.5
    spec = NetworkSpec("units", populations=[
        _source("SRC"),
        PopulationSpec("LOGU", 1, LOG, tau=(tau_log,), eta=(0.2,), init=(0.0,)),
        PopulationSpec("SIG", 1, SIGMOID, tau=(tau_sig,), beta=(2.0,), eta=(0.5,), init=(0.1,))],
        projections=[ProjectionSpec("SRC->LOGU", "SRC", "LOGU", 0, 0.01, ((0, 0),), (1.0,)),
                     ProjectionSpec("SRC->SIG", "SRC", "SIG", 0, 0.01, ((0, 0),), (1.0,))])
    net = Network(CFG, seed=1, spec=spec)
    net.set_source("SRC", drive)            # before the first block: held since ever
    x = _run(net, 100)                      # 1 s
    t = DT * np.arange(1, len(x) + 1)
    for col, tau, x0, target in ((1, tau_log, 0.0, np.log(1 + drive - 0.2)),    # eq:log
                                 (2, tau_sig, 0.1, 1 / (1 + np.exp(-2 * (drive - 0.5))))):
        euler = target + (x0 - target) * (1 - DT / tau) ** np.arange(1, len(x) + 1)
        assert np.allclose(x[:, col], euler, rtol=0, atol=1e-12)
        exact = target + (x0 - target) * np.exp(-t / tau)
        assert np.max(np.abs(x[:, col] - exact)) < 0.02 * abs(x0 - target)   # Euler error
        assert abs(x[-1, col] - target) < 1e-8


def _act_net(init=0.5):
    spec = NetworkSpec("act", populations=[
        _source("ERR"), _source("RST"),
        PopulationSpec("ACT", 1, ACT, init=(init,), tau_slow=CFG.values["ACT"]["tau_slow"])],
        projections=[ProjectionSpec("ERR->ACT", "ERR", "ACT", 0, 0.01, ((0, 0),), (1.0,)),
                     ProjectionSpec("RST->ACT", "RST", "ACT", 1, 0.01, ((0, 0),), (1.0,))])
    return Network(CFG, seed=1, spec=spec)


def test_act_reset_and_decay_follow_their_closed_forms():
    a = CFG.values["ACT"]
    steps = np.arange(1, 100 * 16 + 1)
    # CHG input >= 0.1: du/dt = -40 u
    net = _act_net()
    net.set_source("RST", 1.0)
    x = _run(net, 100)[:, 2]
    assert np.allclose(x, 0.5 * (1 - 40 * DT) ** steps, atol=1e-12)
    assert np.allclose(x, 0.5 * np.exp(-40 * DT * steps), atol=0.01 * 0.5)
    # sigma(I) < theta_ACT: du/dt = u (sigma(I) - theta_ACT), eq:act1
    net = _act_net()
    y = 1 / (1 + np.exp(-a["g"] * (0.0 - a["theta"])))
    x = _run(net, 100)[:, 2]
    rate = y - a["y_min"]
    assert rate < 0
    assert np.allclose(x, 0.5 * (1 + DT * rate) ** steps, atol=1e-12)
    # sigma(I) > theta_ACT: climbs towards 1 (eq:act2), with the extra push of gamma*dY
    net = _act_net(init=0.0 + 1e-3)
    net.set_source("ERR", 3.0)
    x = _run(net, 300)[:, 2]
    assert np.all(np.diff(x) > 0) and 0.05 < x[-1] < 1.0


def test_an_impulse_arrives_exactly_one_delay_later():
    spec = NetworkSpec("delays", populations=[
        _source("SRC"),
        PopulationSpec("D20", 1, LOG, tau=(0.01,), eta=(0.0,), init=(0.0,)),
        PopulationSpec("D10", 1, LOG, tau=(0.01,), eta=(0.0,), init=(0.0,))],
        projections=[ProjectionSpec("SRC->D20", "SRC", "D20", 0, 0.020, ((0, 0),), (1.0,)),
                     ProjectionSpec("SRC->D10", "SRC", "D10", 0, 0.010, ((0, 0),), (1.0,))])
    net = Network(CFG, seed=1, spec=spec)
    x = _run(net, 8, per_block=lambda n, k: n.set_source("SRC", 1.0 if k == 3 else 0.0))
    first_src = np.flatnonzero(x[:, 0] > 0)[0]
    for col, delay in ((1, 0.020), (2, 0.010)):
        lag = int(round(delay / DT))
        # the unit's input at time t is SRC(t - delay); Euler shows it one substep later
        assert np.all(x[:first_src + lag + 1, col] == 0.0)
        assert x[first_src + lag + 1, col] > 0.0


def _dh_net(lam=0.0, lrate=100.0, n_e=2, n_c=1, init=0.5, w_sum=1.0):
    spec = NetworkSpec("dh", populations=[
        _source("E", n_e, 0.5, tau_fast=0.01, tau_mid=0.05),
        _source("C", n_c, 0.5, tau_fast=0.01, tau_mid=0.05, dh_ports=(0, 1, 0.2))],
        projections=[ProjectionSpec(
            "E->C", "E", "C", 0, 0.02, tuple((i, j) for i in range(n_e) for j in range(n_c)),
            init if isinstance(init, UniformWeights) else (init,) * (n_e * n_c), rule=DH,
            lrate=lrate, w_sum=w_sum, lam=lam)])
    return Network(CFG, seed=1, spec=spec)


def test_dh_rule_grows_the_weight_of_an_error_that_a_rise_of_c_lowers():
    """eq:rga21 on synthetic signals: e0 falls, e1 rises 0.25 s after c rises."""
    rng = np.random.default_rng(7)
    freqs, phases = rng.uniform(0.3, 3.0, 8), rng.uniform(0, 2 * np.pi, 8)

    def c(t):
        return 0.5 + 0.05 * np.sin(2 * np.pi * freqs * t[..., None] + phases).sum(-1)

    lag = 0.25     # longer than Delta t (0.2 s) minus the 20 ms connection delay

    def drive(net, k):
        t = np.array(k * 0.01)
        net.set_source("C", c(t))
        net.set_source("E", [1.0 - c(t - lag), c(t - lag)])

    net = _dh_net()
    w0 = net.plastic_weights.copy()
    _run(net, 2000, per_block=drive)
    dw = net.plastic_weights - w0
    assert dw[0] > 0.05 and dw[1] < -0.05


def test_normalisation_drives_incoming_and_outgoing_sums_to_w_sum():
    """eq:w_norm as in notes §3.6, with no Hebbian term (constant signals)."""
    net = _dh_net(lam=0.03, lrate=500.0, n_e=3, n_c=3, init=UniformWeights(0.02, 0.1),
                  w_sum=1.2)
    b = net.built

    def w_in(w):
        return np.array([w[b.post[b.plastic] == u].sum() for u in b.populations["C"]])

    def w_out(w):
        return np.array([w[b.pre[b.plastic] == u].sum() for u in b.populations["E"]])

    start = net.plastic_weights
    assert np.all(w_in(start) < 0.4)
    _run(net, 500)
    end = net.plastic_weights
    assert np.allclose(w_in(end), 1.2, rtol=0.01) and np.allclose(w_out(end), 1.2, rtol=0.01)


def _spinal(seed=3, **kw):
    net = Network(CFG, seed=seed, **kw)
    net.set_noise(False)
    net.set_sp_target(DATA["B2_SP"])
    return net


def test_input_correlation_keeps_weights_below_w_max_and_sums_at_w_sum():
    """eq:inp_corr with renormalisation to w_sum and clipping at w_max (notes §3.6)."""
    def ic_view(net):
        b = net.built
        ic = b.rule[b.plastic] == 2
        return ic, b.post[b.plastic][ic], b.w_max[b.plastic][ic], b.w_sum[b.plastic][ic]

    # renormalisation alone (negligible rates): the initial 0.1's become w_sum/N
    net = _spinal()
    net.learning_rate_scale = 1e-12
    ic, posts, w_max, w_sum = ic_view(net)
    assert not np.allclose(net.plastic_weights[ic], w_sum / 18)
    net.step_block(DATA["aff_table"][0])
    w = net.plastic_weights[ic]
    for u in np.unique(posts):
        assert np.allclose(w[posts == u], w_sum[posts == u] / np.sum(posts == u), atol=1e-12)
    # strong learning: weights move a lot, never above w_max, and the sums stay at w_sum up
    # to one update's increment (sums are renormalised before every update)
    net = _spinal()
    net.learning_rate_scale = 3.0
    w0 = net.plastic_weights[ic]
    deviation, clipped = [], False
    for k in range(1000):
        net.step_block(DATA["aff_table"][k % 500])
        w = net.plastic_weights[ic]
        assert np.all(w <= w_max)
        clipped |= bool(np.any(w == w_max))
        deviation.append(max(abs(w[posts == u].sum() / w_sum[posts == u][0] - 1)
                             for u in np.unique(posts)))
    assert clipped and np.max(np.abs(w / w0 - 1)) > 0.5
    deviation = np.array(deviation[100:])          # after the 1 s start-up transient
    assert deviation.max() < 0.05 and deviation.mean() < 0.02


def test_act_climbs_while_the_error_stays_high_and_resets_when_s_p_changes():
    net = _spinal()
    act, chg = net.populations["ACT"][0], net.populations["CHG"][0]
    trace = []
    for _ in range(600):
        net.step_block(DATA["aff_table"][0])
        trace.append(net.activities[act])
    trace = np.array(trace)
    assert trace[75] < 1e-6                        # held in reset while CHG sees S_P settle
    assert np.all(np.diff(trace[150:]) > 0) and trace[-1] > 0.3
    net.set_sp_target(DATA["B1_SP"])
    after = []
    for _ in range(30):
        net.step_block(DATA["aff_table"][0])
        after.append(net.activities[[act, chg]])
    after = np.array(after)
    assert after[:, 1].max() > 0.1                 # CHG detects the change ...
    assert after[-1, 0] < 0.05 * trace[-1]         # ... and ACT resets


def test_same_seed_is_bit_identical_and_other_seeds_differ():
    def run(seed):
        net = Network(CFG, seed=seed)
        net.set_sp_target(DATA["B2_SP"])
        for k in range(300):
            net.step_block(DATA["aff_table"][k % 500])
        return net.activities, net.plastic_weights
    a1, w1 = run(5)
    a2, w2 = run(5)
    a3, w3 = run(6)
    assert np.array_equal(a1, a2) and np.array_equal(w1, w2)
    assert not np.allclose(a1, a3) and not np.allclose(w1, w3)


def test_state_restores_bit_for_bit():
    """Taken 50 blocks before the end of a noise batch (the next one is being drawn ahead), the
    state continues past it bit for bit, in the network itself, in another one, and as a network
    whose state was never taken."""
    start = 450
    never_saved = Network(CFG, seed=4)
    net = Network(CFG, seed=4)
    for n in (net, never_saved):
        n.set_sp_target(DATA["B2_SP"])
        for k in range(start):
            n.step_block(DATA["aff_table"][k % 500])
    state = net.get_state()

    def tail(n, network=net):
        out = [network.step_block(DATA["aff_table"][(start + k) % 500]) for k in range(n)]
        return np.array(out), network.activities, network.plastic_weights, network.t

    first = tail(120)
    net.set_state(state)
    second = tail(120)
    other = Network(CFG, seed=99)
    other_state = net.get_state()
    with pytest.raises(ValueError):
        Network(load_config("synergistic"), seed=4).set_state(other_state)
    other.set_state(state)
    third = tail(120, other)
    fourth = tail(120, never_saved)
    for a, b, c, d in zip(first, second, third, fourth):
        assert np.array_equal(a, b) and np.array_equal(a, c) and np.array_equal(a, d)


def test_controls_noise_learning_rate_gain_and_sp_pattern():
    base = Network(CFG, seed=8)
    base.set_sp_target(DATA["B2_SP"])
    quiet = Network(CFG, seed=8)
    quiet.set_sp_target(DATA["B2_SP"])
    quiet.set_noise(False)
    frozen = Network(CFG, seed=8)
    frozen.set_sp_target(DATA["B2_SP"])
    frozen.learning_rate_scale = 0.0
    rules = np.array([r for _, _, r in frozen.plastic_synapses])
    w_frozen = frozen.plastic_weights
    for k in range(100):
        aff = DATA["aff_table"][k % 500]
        base.step_block(aff), quiet.step_block(aff), frozen.step_block(aff)
    assert not np.allclose(base.activities, quiet.activities)      # noise acts
    learned = rules != "chg"
    assert np.array_equal(frozen.plastic_weights[learned], w_frozen[learned])
    assert not np.allclose(base.plastic_weights[learned], w_frozen[learned])
    # the gain knob multiplies beta of M and S_A only
    gain = Network(CFG, seed=8)
    beta0 = gain._beta.copy()
    gain.set_gain(m_slope_scale=2.0, sa_slope_scale=0.5)
    ratio = gain._beta / beta0
    pops = gain.populations
    assert np.allclose(ratio[pops["M"]], 2.0) and np.allclose(ratio[pops["S_A"]], 0.5)
    others = np.setdiff1d(np.flatnonzero(np.isfinite(beta0)), np.r_[pops["M"], pops["S_A"]])
    assert others.size > 30 and np.all(ratio[others] == 1.0)
    # S_P from II at rest (notes §3.8): the original's patterns for configurations 3 and 1
    static = Network(load_config("static"), seed=1)
    assert np.allclose(static.sp_pattern_from_II(DATA["B1_SP_II_ss"]), DATA["B1_SP"], atol=1e-12)
    assert np.allclose(base.sp_pattern_from_II(DATA["B1_SP_II_ss"]), DATA["B2_SP"], atol=1e-12)
    a_ii = np.log1p(np.maximum(4 * DATA["B1_SP_II_ss"] - np.array(CFG["A"]["thresh_II"]), 0))
    gain.set_gain(1.0, 1.5)
    expected = 1 / (1 + np.exp(-1.5 * 3.0 * (a_ii - np.array(CFG["S_A"]["eta"]))))
    assert np.allclose(gain.sp_pattern_from_II(DATA["B1_SP_II_ss"]), expected)


def test_alpha_output_is_the_activity_one_motor_delay_before_the_next_block():
    net = Network(CFG, seed=2)
    alpha = net.populations["alpha"]
    sub = int(round(0.010 / DT))
    lag = int(round(CFG.values["delays"]["motor"] / DT))
    for k in range(5):
        out = net.step_block(DATA["aff_table"][k])
        recent = net.recent_activity(lag + 1)
        assert np.array_equal(out, recent[alpha, 0])
    assert sub < lag


def test_giving_a_null_link_a_weight_makes_it_count():
    """Zero-weight static links are left out of the input sums until they get a weight."""
    nets = [Network(CFG, seed=2) for _ in range(2)]
    for net in nets:
        net.set_noise(False)
        net.set_sp_target(DATA["B2_SP"])
        for k in range(50):
            net.step_block(DATA["aff_table"][k])
    state = nets[1].get_state()
    table = nets[1].synapse_table()
    pairs = set(zip(table["pre"], table["post"]))
    assert ("CE1", "CE5") in pairs and nets[1].weights[
        list(zip(table["pre"], table["post"])).index(("CE1", "CE5"))] == 0.0   # unrelated
    assert nets[1].set_weights(["CE1"], ["CE5"], [2.0]) == 1
    for k in range(50, 60):
        for net in nets:
            net.step_block(DATA["aff_table"][k])
    ce5 = nets[0].populations["CE"][5]
    assert nets[1].activities[ce5] != nets[0].activities[ce5]
    nets[1].set_state(state)                   # back to before the change, bit for bit
    for k in range(50, 60):
        nets[1].step_block(DATA["aff_table"][k])
    assert np.array_equal(nets[1].activities, nets[0].activities)


def test_noisy_units_have_the_langevin_stationary_spread():
    """eq:langevin by Euler-Maruyama, noise not divided by tau (notes §3.3): with a constant
    input the unit is an Ornstein-Uhlenbeck process of variance sigma^2 tau / 2."""
    sigma, tau = 0.63, 0.14
    spec = NetworkSpec("noise", populations=[
        _source("SRC"),
        PopulationSpec("C", 4, SIGMOID, tau=(tau,) * 4, beta=(1.63,) * 4, eta=(2.0,) * 4,
                       init=(0.3,) * 4, noise_sigma=sigma)],
        projections=[ProjectionSpec("SRC->C", "SRC", "C", 0, 0.01,
                                    tuple((0, j) for j in range(4)), (1.0,) * 4)])
    net = Network(CFG, seed=11, spec=spec)
    net.set_source("SRC", 2.0)
    x = _run(net, 20000)[:, 1:]                    # 200 s, 4 units
    x = x[len(x) // 20:]                           # after the initial transient
    assert np.mean(x) == pytest.approx(0.5, abs=0.02)          # sigma(beta (2 - 2)) = 0.5
    assert np.std(x) == pytest.approx(sigma * np.sqrt(tau / 2), rel=0.08)


def test_close_ends_the_noise_thread_and_the_network_goes_on_the_same():
    """The batch after the current one is drawn ahead in a thread; close() ends it (no thread
    outlives a trial) and the network continues with the same noise as one never closed."""
    import threading

    before = set(threading.enumerate())
    nets = [Network(CFG, seed=6) for _ in range(2)]
    in_turn = Network(CFG, seed=6, noise_ahead=False)     # draws each batch when it needs it
    out = [[], [], []]
    for k in range(1100):                       # across two noise batches (500 blocks each)
        for i, net in enumerate([*nets, in_turn]):
            out[i].append(net.step_block(DATA["aff_table"][k % 500]))
        if k in (10, 700):
            nets[0].close()
            assert nets[0]._noise_thread is None
    assert len(set(threading.enumerate()) - before) == 2    # each has drawn its third batch ahead
    assert in_turn._noise_thread is None
    for net in nets:
        net.close()
    assert not set(threading.enumerate()) - before
    assert np.array_equal(np.array(out[0]), np.array(out[1]))
    assert np.array_equal(np.array(out[0]), np.array(out[2]))
