"""cosim.views.animate on small synthetic runs with consistent arm kinematics: frame counts and
durations of MP4 and GIF, decoding, the hand drawn where the file says it is, muscle geometry
rebuilt from the rest pose, the fallbacks, the two clips and the one-line errors."""
from __future__ import annotations

import argparse
import math

import numpy as np
import pytest
from PIL import Image

from cosim.core.record import RunWriter, load_run
from cosim.views import animate
from cosim.views.animate import (
    HAND_COLOR,
    AnimationError,
    ArmAnimation,
    RestPose,
    add_animate_parser,
    animate_run,
    arm_track,
    frame_count,
    gif_durations_ms,
    muscle_attachments,
    write_run_clips,
)

L1 = L2 = 0.3
# arm6's rest pose q = (0, pi/2) and insertion points (notes 1.2), and the segments carrying them
GEOMETRY = {"shoulder": [0.0, 0.0], "elbow": [0.3, 0.0], "hand": [0.3, 0.3],
            "muscles": [[[-0.01, 0.04], [0.29, 0.03]], [[0.0, 0.05], [0.1, 0.04]],
                        [[0.01, -0.05], [0.11, -0.04]], [[0.0, -0.04], [0.3, -0.03]],
                        [[0.2, 0.02], [0.29, 0.03]], [[0.2, -0.02], [0.3, -0.03]]]}
ATTACHED = [("trunk", "forearm"), ("trunk", "upper arm"), ("trunk", "upper arm"),
            ("trunk", "forearm"), ("upper arm", "forearm"), ("upper arm", "forearm")]
PLANT = (["hand_x", "hand_y", "q_shoulder", "q_elbow"] + [f"length_{i}" for i in range(6)]
         + [f"tension_{i}" for i in range(6)])
UNITS = [f"alpha{i}" for i in range(6)]
DT = 0.01
needs_ffmpeg = pytest.mark.skipif(animate.ffmpeg_executable() is None,
                                  reason="no ffmpeg binary (imageio-ffmpeg not installed)")


def _points(q1, q2):
    """Elbow, hand and the (6, 2, 2) insertion points of arm6 at joint angles q1, q2."""
    rest = RestPose.from_geometry(GEOMETRY)
    q1, q12 = np.atleast_1d(q1), np.atleast_1d(q1 + q2)
    elbow = L1 * np.column_stack([np.cos(q1), np.sin(q1)])
    hand = elbow + L2 * np.column_stack([np.cos(q12), np.sin(q12)])
    muscles = np.stack([np.stack([rest.place(seg, rest.to_local(seg, p), q1, q12, elbow)
                                  for seg, p in zip(ATTACHED[i], GEOMETRY["muscles"][i])], axis=1)
                        for i in range(6)], axis=1)
    return elbow, hand, muscles


def make_run(path, *, n_train=2, train_s=1.0, reaches=3, hold_s=0.5, geometry=GEOMETRY,
             plant_names=PLANT):
    """Joint angles swinging smoothly; hand, lengths and tensions computed from them exactly."""
    schedule = [("train", train_s, (0.25 + 0.05 * k, 0.35), -1) for k in range(n_train)]
    for k in range(reaches):
        angle = 2 * math.pi * k / 8
        schedule += [("center", hold_s, (0.3, 0.3), -2),
                     ("target", hold_s, (0.3 + 0.1 * math.cos(angle), 0.3 + 0.1 * math.sin(angle)), k)]
    n = round(sum(s[1] for s in schedule) / DT)
    t = np.arange(1, n + 1) * DT
    q1 = 0.3 * np.sin(1.3 * t)
    q2 = math.pi / 2 + 0.4 * np.sin(0.9 * t + 0.5)
    _, hand, muscles = _points(q1, q2)
    signals = {"hand_x": hand[:, 0], "hand_y": hand[:, 1], "q_shoulder": q1, "q_elbow": q2}
    for i in range(6):
        signals[f"length_{i}"] = np.linalg.norm(muscles[:, i, 1] - muscles[:, i, 0], axis=1)
        signals[f"tension_{i}"] = 10 + 5 * np.sin(t + i)
    alpha = 0.5 + 0.4 * np.sin(t[:, None] * 2 + np.arange(6))
    meta = {"config": "synthetic", "seed": 0}
    if geometry is not None:
        meta["geometry"] = geometry
    with RunWriter(path, meta=meta, unit_names=UNITS, weight_names=[], plant_signal_names=plant_names,
                   block_dt=DT, dtype="float64") as writer:
        row = 0
        for index, (phase, duration, target, target_id) in enumerate(schedule):
            t_start = row * DT
            for _ in range(round(duration / DT)):
                plant = [signals[name][row] for name in plant_names]
                writer.append_block(t[row], alpha[row], [], plant, target, np.zeros(6))
                row += 1
            writer.add_presentation(index=index, phase=phase, t_start=t_start, t_end=row * DT,
                                    target_xy=target, target_id=target_id)
    return load_run(path)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return make_run(tmp_path_factory.mktemp("anim") / "run.h5")


def hand_pixel(frame: np.ndarray, animation: ArmAnimation, tolerance: int = 40) -> np.ndarray:
    """(column, row) centroid of the pixels of the hand marker's colour inside the arm's axes
    (the key below the axes shows the marker too)."""
    rgb = np.array([int(HAND_COLOR[i:i + 2], 16) for i in (1, 3, 5)])
    mask = np.all(np.abs(frame.astype(int) - rgb) <= tolerance, axis=2)
    box = animation.axes.bbox
    height = frame.shape[0]
    inside = np.zeros_like(mask)
    inside[int(height - box.y1):int(height - box.y0), int(box.x0):int(box.x1)] = True
    mask &= inside
    assert mask.sum() > 20, "hand marker not found in the frame"
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean(), rows.mean()])


def test_muscles_follow_the_joint_angles_from_the_rest_pose(run):
    rest = RestPose.from_geometry(GEOMETRY)
    fit = dict(q1=run.signal("q_shoulder"), q2=run.signal("q_elbow"),
               lengths=np.column_stack([run.signal(f"length_{i}") for i in range(6)]))
    assert muscle_attachments(rest, GEOMETRY["muscles"], **fit) == ATTACHED
    assert muscle_attachments(rest, GEOMETRY["muscles"]) == ATTACHED   # nearest-segment rule
    track = arm_track(run, 0.0, 2.0)
    assert track.muscle_source == "rest pose + joint angles"
    lengths = np.linalg.norm(track.muscles[:, :, 1] - track.muscles[:, :, 0], axis=2)
    recorded = np.column_stack([run.signal(f"length_{i}") for i in range(6)])[:len(track.t)]
    np.testing.assert_allclose(lengths, recorded, atol=1e-9)
    np.testing.assert_allclose(track.elbow[:, 0] ** 2 + track.elbow[:, 1] ** 2, L1 ** 2)
    assert track.phase_label[0] == "training 1/2"
    later = arm_track(run, 2.0, 5.0)
    assert later.phase_label[0] == "center-out 1/3: hold at center"
    assert later.phase_label[-1] == "center-out 3/3: reach to target 2"


def test_attachments_fit_the_lengths_or_fall_back_to_the_nearest_segment():
    rest = RestPose.from_geometry(GEOMETRY)
    q1 = np.linspace(-0.1, 0.8, 50)
    q2 = np.linspace(0.5, 2.4, 50)[::-1]
    elbow = L1 * np.column_stack([np.cos(q1), np.sin(q1)])
    # a point just beside the elbow, carried by the upper arm: nearest would say forearm
    tricky = np.array([[[0.0, 0.05], [0.29, 0.02]]])
    a = rest.place("trunk", rest.to_local("trunk", tricky[0, 0]), q1, q1 + q2, elbow)
    b = rest.place("upper arm", rest.to_local("upper arm", tricky[0, 1]), q1, q1 + q2, elbow)
    length = np.linalg.norm(b - a, axis=1)[:, None]
    assert muscle_attachments(rest, tricky) == [("trunk", "forearm")]
    assert muscle_attachments(rest, tricky, q1=q1, q2=q2, lengths=length) == [("trunk", "upper arm")]
    # lengths that are not point distances (arm26's Hill lengths): the nearest-segment rule
    assert muscle_attachments(rest, tricky, q1=q1, q2=q2, lengths=0.5 * length) == [("trunk", "forearm")]
    # arm26's rest-pose drawing points (L1 = 0.309 m, L2 = 0.333 m, q = (0, pi/2))
    arm26 = RestPose.from_geometry({"shoulder": [0, 0], "elbow": [0.309, 0], "hand": [0.309, 0.333]})
    points = [[[0, 0.03], [0.275, 0.083]], [[0, 0.03], [0.1545, 0.03]], [[0, -0.03], [0.1545, -0.03]],
              [[0, -0.03], [0.329, 0.083]], [[0.1545, 0.027], [0.282, 0.083]],
              [[0.1545, -0.018], [0.327, 0.083]]]
    assert muscle_attachments(arm26, points) == ATTACHED


def test_frame_shows_the_hand_where_the_file_says(run):
    track = arm_track(run, 0.0, 3.0)
    animation = ArmAnimation(track, t_from=0.0, speed=1.0, fps=30)
    assert animation.n_frames == 90
    for k in (0, 37, 89):
        frame = animation.frame(k)
        assert frame.shape == (640, 720, 3) and frame.dtype == np.uint8
        row = animation.row_of_frame(k)
        # the last recorded row at or before the frame's time (the first row for earlier frames)
        assert row == 0 or track.t[row] <= k / 30 + 1e-9 < track.t[row] + DT
        expected = animation.data_to_pixel(run.hand[row])
        pixel = hand_pixel(frame, animation)
        assert np.linalg.norm(pixel - expected) <= 2.0, (k, pixel, expected)


@needs_ffmpeg
def test_mp4_has_the_expected_frames_and_duration_and_decodes(run, tmp_path):
    import imageio_ffmpeg

    report = animate_run(run, tmp_path / "clip.mp4", t_from=0.5, t_to=2.5, speed=1.0, fps=30)
    assert report.path.suffix == ".mp4" and report.frames == 60 and report.video_s == 2.0
    reader = imageio_ffmpeg.read_frames(str(report.path))
    meta = next(reader)
    frames = [np.frombuffer(f, np.uint8).reshape(meta["size"][1], meta["size"][0], 3)
              for f in reader]
    assert len(frames) == 60 and meta["fps"] == 30 and meta["size"] == (720, 640)
    assert meta["duration"] == pytest.approx(2.0, abs=1 / 30)
    # frame 30 shows t = 1.5 s; H.264's colour subsampling blurs the marker's edge, not its centre
    animation = ArmAnimation(arm_track(run, 0.5, 2.5), t_from=0.5, n_frames=60)
    row = animation.row_of_frame(30)
    assert np.linalg.norm(hand_pixel(frames[30], animation, tolerance=60)
                          - animation.data_to_pixel(animation.track.hand[row])) <= 2.0


def test_gif_has_the_same_frames_and_an_exact_total_duration(run, tmp_path, monkeypatch):
    monkeypatch.setattr(animate, "ffmpeg_executable", lambda: None)   # as without imageio-ffmpeg
    report = animate_run(run, tmp_path / "clip.mp4", t_from=0.0, t_to=1.0, speed=0.5, fps=20)
    assert report.path == tmp_path / "clip.gif" and report.frames == 40
    animation = ArmAnimation(arm_track(run, 0.0, 1.0), t_from=0.0, speed=0.5, fps=20, n_frames=40)
    with Image.open(report.path) as gif:
        assert gif.n_frames == 40
        durations = []
        for k in range(gif.n_frames):
            gif.seek(k)
            durations.append(gif.info["duration"])
            if k in (0, 25):
                decoded = np.asarray(gif.convert("RGB"))
                drawn = animation.frame(k)
                assert np.mean(np.abs(decoded.astype(int) - drawn)) < 3.0   # palette rounding only
                row = animation.row_of_frame(k)
                assert np.linalg.norm(hand_pixel(decoded, animation)
                                      - animation.data_to_pixel(run.hand[row])) <= 2.0
    assert sum(durations) == 2000
    assert gif_durations_ms(3, 30) == [30, 40, 30] and sum(gif_durations_ms(90, 30)) == 3000


def test_plant_without_insertion_points_draws_schematic_muscles(tmp_path):
    geometry = {**GEOMETRY, "muscles": []}
    bare = make_run(tmp_path / "run.h5", reaches=0, geometry=geometry,
                    plant_names=["hand_x", "hand_y"])   # no joint angles, lengths or tensions
    track = arm_track(bare, 0.0, 2.0)
    assert track.muscle_source == "schematic"
    np.testing.assert_allclose(np.linalg.norm(track.hand - track.elbow, axis=1), L2, atol=1e-6)
    assert np.isfinite(track.muscles).all()
    animation = ArmAnimation(track, t_from=0.0, n_frames=5)
    assert animation.frame(4).shape == (640, 720, 3)
    with pytest.raises(AnimationError, match="no muscle tensions"):
        arm_track(bare, 0.0, 2.0, color_by="tension")


def test_run_clips_cover_first_training_and_last_center_out_round(tmp_path):
    # 8 reaches to 3 distinct targets: the last round is the last 3 reaches and their holds
    source = make_run(tmp_path / "run.h5", n_train=3, train_s=1.0, reaches=8, hold_s=0.25)
    source.presentations = [{**p, "target_id": p["target_id"] % 3 if p["target_id"] >= 0 else
                             p["target_id"]} for p in source.presentations]
    reports = write_run_clips(source, tmp_path, first_presentations=2, speed=2.0, fps=10,
                              video_format="gif")
    assert [r.path.name for r in reports] == ["anim_training_first.gif", "anim_center_out_last.gif"]
    assert reports[0].simulated_s == (0.0, 2.0) and reports[0].frames == 10
    assert reports[1].simulated_s == pytest.approx((3.0 + 5 * 0.5, 7.0))
    assert reports[1].frames == frame_count(1.5, 2.0, 10) == 7
    for report in reports:
        with Image.open(report.path) as gif:
            assert gif.n_frames == report.frames


def _cli(*argv):
    parser = argparse.ArgumentParser(prog="cosim")
    add_animate_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["animate", *argv])
    return args.func(args)


def test_bad_input_fails_with_one_clear_error(run, tmp_path):
    with pytest.raises(FileNotFoundError, match="no results folder"):
        _cli(str(tmp_path / "missing"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no run.h5"):
        _cli(str(tmp_path / "empty"))
    with pytest.raises(AnimationError, match="--from 2 s is after --to 1 s"):
        _cli(str(run.path), "--from", "2", "--to", "1")
    with pytest.raises(AnimationError, match="no rows|no recorded rows"):
        _cli(str(run.path), "--from", "50", "--to", "60", "--out", str(tmp_path / "x.gif"))
    no_plant = make_run(tmp_path / "noplant.h5", reaches=0, plant_names=["q_shoulder"])
    with pytest.raises(AnimationError, match="no plant signals hand_x, hand_y"):
        _cli(str(no_plant.path), "--out", str(tmp_path / "y.gif"))
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    with pytest.raises(AnimationError, match="cannot open"):
        _cli(str(tmp_path / "junk.h5"))
    with pytest.raises(AnimationError, match=".mp4 or .gif"):
        _cli(str(run.path), "--out", str(tmp_path / "clip.avi"))
    with pytest.raises(AnimationError, match="no recorded rows between 60 s and 60 s"):
        _cli(str(run.path), "--from", "60", "--out", str(tmp_path / "z.gif"))
    with pytest.raises(SystemExit):
        _cli(str(run.path), "--speed", "0")


def test_command_line_defaults_write_the_start_of_the_run(run, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(animate, "DEFAULT_WINDOW_S", 1.0)
    monkeypatch.setattr(animate, "ffmpeg_executable", lambda: None)
    assert _cli(str(run.path), "--fps", "10") == 0   # RESULTS/animation.mp4 -> .gif without ffmpeg
    written = run.path.parent / "animation.gif"
    assert "10 frames, 1.0 s of video for 0–1 s simulated" in capsys.readouterr().out
    with Image.open(written) as gif:
        assert gif.n_frames == 10
