"""The closed loop: plant FMU + brain through the 10 ms exchange, and `cosim run`."""
import json
import math

import h5py
import numpy as np
import pytest

from brain import Network, load_config
from cosim.cli import main
from cosim.core.loop import ClosedLoop
from cosim.core.plant import Plant, inverse_kinematics
from cosim.core.protocols import Presentation
from cosim.core.record import RUN_DATASETS, load_run
from cosim.core.trial_setup import loop_config, target_patterns

START = (0.0, math.pi / 2)


def _closed_loop(config, seed, target_xy, seconds, noise=True):
    plant = Plant(start_pose=START)
    net = Network(loop_config(load_config(config)), seed=seed)
    net.set_noise(noise)
    sp = target_patterns(net, [Presentation(0, "target", seconds, target_xy, 0)], plant)
    net.set_sp_target(sp[target_xy])
    loop = ClosedLoop(plant, net)
    hands = []
    for _ in range(round(seconds / 0.1)):
        loop.run(10)
        hands.append(plant.record()[0:2].copy())
    plant.close()
    return np.array(hands), net


def test_static_network_brings_the_hand_to_a_target():
    target = (0.3 + 0.1 * math.cos(math.pi / 4), 0.3 + 0.1 * math.sin(math.pi / 4))
    hands, _ = _closed_loop("static", 1, target, 10.0, noise=False)
    start_distance = math.dist((0.3, 0.3), target)
    final_distance = np.linalg.norm(hands[-20:] - target, axis=1).mean()
    # the static network is hand-set near the optimum: within 10 s the hand is well inside half
    # the starting distance (the paper's center-out error for it is 2.9 cm over 5 s holds)
    assert final_distance < 0.5 * start_distance


def test_same_seed_gives_identical_closed_loop_and_other_seed_differs():
    target = (0.35, 0.32)
    a, net_a = _closed_loop("spinal", 7, target, 2.0)
    b, net_b = _closed_loop("spinal", 7, target, 2.0)
    c, _ = _closed_loop("spinal", 8, target, 2.0)
    assert np.array_equal(a, b)
    assert np.array_equal(net_a.activities, net_b.activities)
    assert np.array_equal(net_a.plastic_weights, net_b.plastic_weights)
    assert not np.array_equal(a, c)


def test_target_pattern_is_the_S_A_activity_at_rest_on_the_target():
    """S_P for a target equals what S_A settles to when the arm is held at rest there."""
    target = (0.35, 0.32)
    pose = inverse_kinematics(*target)
    plant = Plant(start_pose=pose)
    net = Network(loop_config(load_config("static")), seed=1, heterogeneity=False)
    sp = target_patterns(net, [Presentation(0, "target", 1.0, target, 0)], plant)[target]
    afferents = plant.afferents()
    for _ in range(100):          # 1 s with the arm frozen (no motor command reaches it)
        net.step_block(afferents)
    plant.close()
    s_a = net.activities[net.populations["S_A"]]
    assert np.allclose(s_a, sp, atol=1e-6)


def test_cosim_run_smoke(tmp_path):
    out = tmp_path / "smoke"
    code = main(["run", "--config", "spinal", "--seed", "2", "--out", str(out), "--no-progress",
                 "--train-targets", "2", "--presentation-s", "3", "--center-out-reps", "1",
                 "--hold-s", "1"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"] == "spinal" and summary["seed"] == 2
    assert summary["simulated_s"] == pytest.approx(2 * 3 + 16 * 1, abs=0.011)
    assert len(summary["presentation_errors_m"]) == 2 + 16
    assert summary["center_out_error_cm"] is not None and summary["wall_s"] > 0
    assert {"numpy", "fmpy", "numba"} <= set(summary["versions"])
    for name in ("fig2_training.png", "fig3_center_out.png", "fig4_reach_profiles.png"):
        assert (out / name).stat().st_size > 10_000
    run = load_run(out / "run.h5")
    assert run.meta["seed"] == 2 and run.meta["config"] == "spinal"
    assert run.t.size == round(22 / 0.01)
    assert len(run.presentations) == 18
    assert run.weights_every == 50                        # the protocol's 500 ms
    with h5py.File(out / "run.h5", "r") as f:             # the protocol's gzip level 1, everywhere
        assert {f[name].compression for name in RUN_DATASETS} == {"gzip"}
        assert {f[name].compression_opts for name in RUN_DATASETS} == {1}


def test_missing_fmu_is_a_clear_error(tmp_path, capsys):
    code = main(["run", "--plant", str(tmp_path / "nothing.fmu"), "--no-progress",
                 "--train-targets", "1", "--presentation-s", "1", "--center-out-reps", "0"])
    assert code == 2
    err = capsys.readouterr().err
    assert "nothing.fmu" in err and "Traceback" not in err


def test_broken_fmu_is_a_clear_error(tmp_path, capsys):
    broken = tmp_path / "broken.fmu"
    broken.write_bytes(b"this is not a zip archive")
    code = main(["run", "--plant", str(broken), "--no-progress", "--train-targets", "1",
                 "--presentation-s", "1", "--center-out-reps", "0"])
    assert code == 2
    assert "broken.fmu" in capsys.readouterr().err


def test_exchange_hold_compensation_makes_the_mean_delay_the_papers():
    from cosim.core.loop import CoSimulationError, exchange_hold_compensation
    assert exchange_hold_compensation(0.020, 0.010) == pytest.approx(0.015)
    cfg = loop_config(load_config("spinal"))
    assert cfg["delays"]["afferent"] == pytest.approx(0.015) and cfg["delays"]["motor"] == pytest.approx(0.015)
    with pytest.raises(CoSimulationError, match="shorter than half"):
        exchange_hold_compensation(0.004, 0.010)


def test_motor_command_reaches_the_plant_with_a_20ms_mean_delay():
    """An α step inside the brain shows in the plant's input 15 ms later, held for 10 ms."""
    net = Network(loop_config(load_config("static")), seed=1, heterogeneity=False)
    alpha_idx = net.populations["alpha"]
    afferents = np.zeros(18)
    history, outputs = [], []
    for _ in range(30):
        outputs.append(net.step_block(afferents).copy())
        history.append(net.recent_activity(16)[alpha_idx, :].T)  # the block's 16 substeps
    # output of block k is held by the plant on [t_{k+1}, t_{k+2}); it equals α at t_{k+1} - 15 ms
    substep = 0.000625
    trace = np.concatenate(history)   # α after substep j, j = 1..(16 * 30)
    for k in range(5, 30):
        t_sample = (k + 1) * 0.010 - 0.015
        j = round(t_sample / substep)
        assert np.allclose(outputs[k], trace[j - 1], atol=0, rtol=0)
