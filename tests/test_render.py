"""``harness render``: saved rollouts drawn as a PNG strip with MuJoCo's offscreen renderer."""

import numpy as np
import pytest

from harness.cli import main
from harness.rollout.store import Rollout, write_rollouts


def _rollouts(tmp_path, fall_at=6):
    from harness.sim.env import HumanoidEnv

    env = HumanoidEnv(2)
    s0 = env.reset()
    states, pos, qpos = [s0], [env.body_positions()], [env.qpos.copy()]
    for _ in range(9):
        out = env.step(np.tile(env.neutral_action, (2, 1)))
        states.append(out.states)
        pos.append(env.body_positions())
        qpos.append(env.qpos.copy())
    s, p, q = (np.stack(x, 1).astype(np.float32) for x in (states, pos, qpos))
    rolls = [
        Rollout(caption="a person stands still", states=s[0], body_pos=p[0], qpos=q[0], item=0, family="stand"),
        Rollout(caption="a person waves", states=s[1], body_pos=p[1], qpos=q[1], item=1, family="wave",
                fallen=True, fall_frame=fall_at),
    ]  # fmt: skip
    write_rollouts(tmp_path / "r", rolls, {"method": "hold_neutral"})
    return tmp_path / "r"


def test_render_writes_one_row_per_rollout_and_marks_falls(tmp_path):
    from PIL import Image

    from harness.rollout.render import CAPTION_H

    root = _rollouts(tmp_path)
    out = tmp_path / "strip.png"
    assert main(["render", "--rollouts", str(root), "--out", str(out), "--frames", "3"]) == 0
    img = np.asarray(Image.open(out).convert("RGB"))
    h, w = 240, 200
    assert img.shape == (2 * (h + CAPTION_H), 3 * w, 3)
    body = img[CAPTION_H : CAPTION_H + h, :w]
    assert body.std() > 5  # a rendered scene, not a blank frame
    red = np.array([255, 0, 0])
    second_row_top = h + CAPTION_H + CAPTION_H
    # frames at 0, 4.5 -> 4 and 9: the wave fell at frame 6, so only its last frame is framed in red
    assert (img[second_row_top, 2 * w + 10] == red).all()
    assert not (img[second_row_top, 10] == red).all()
    assert not (img[CAPTION_H, 2 * w + 10] == red).all()


def test_render_picks_families_and_refuses_bad_input(tmp_path):
    root = _rollouts(tmp_path)
    out = tmp_path / "one.png"
    assert main(["render", "--rollouts", str(root), "--out", str(out), "--families", "wave"]) == 0
    with pytest.raises(SystemExit):
        main(["render", "--rollouts", str(root), "--out", str(out), "--families", "jump"])
    with pytest.raises(SystemExit):
        main(["render", "--rollouts", str(root), "--out", str(tmp_path / "x.jpg")])


def test_render_video_plays_every_stored_frame_and_marks_the_fall(tmp_path):
    import av

    from harness.rollout.render import CAPTION_H, FRAME_SIZE

    root = _rollouts(tmp_path)
    out = tmp_path / "clip.mp4"
    assert main(["render", "--rollouts", str(root), "--out", str(out), "--families", "all", "--quiet"]) == 0
    with av.open(str(out)) as container:
        stream = container.streams.video[0]
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
        rate = stream.average_rate
    h, w = FRAME_SIZE
    assert len(frames) == 10  # one video frame per stored frame, at the control rate
    assert rate == 30
    assert frames[0].shape == (h + 2 * CAPTION_H, 2 * w, 3)  # two tiles side by side
    # the wave (second tile, family order) fell at frame 6: red border from then on, not before
    border = (2 * CAPTION_H + h // 2, w + 1)
    for t, frame in enumerate(frames):
        r, g, b = frame[border].astype(int)
        assert (r > 180 and g < 80 and b < 80) == (t >= 6), (t, r, g, b)
    stand = frames[-1][2 * CAPTION_H : 2 * CAPTION_H + h, :w]
    assert stand.std() > 5  # a rendered scene, not a blank tile


def test_render_all_families_lists_each_once_by_name(tmp_path):
    from harness.rollout.render import pick_rows
    from harness.rollout.store import load_rollouts

    rs = load_rollouts(_rollouts(tmp_path))
    assert list(pick_rows(rs, families=["all"])["family"]) == ["stand", "wave"]


def test_odometry_reports_travel_and_turn_from_the_first_frame():
    from harness.rollout.render import odometry

    t = np.linspace(0, 1, 5)
    yaw = np.radians(270) * t  # a turn to the left through +-180, unwrapped
    qpos = np.zeros((5, 7))
    qpos[:, 0], qpos[:, 1] = 3.0 * t + 1, 4.0 * t - 2  # 5 m in all from (1, -2)
    qpos[:, 3], qpos[:, 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    dist, turn = odometry(qpos)
    np.testing.assert_allclose(dist, 5.0 * t, atol=1e-9)
    np.testing.assert_allclose(turn, 270 * t, atol=1e-6)
