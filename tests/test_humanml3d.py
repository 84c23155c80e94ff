"""HumanML3D + AMASS loader on tiny fixtures written in the real on-disk format."""

import csv
import json
import re

import numpy as np
import pytest

from harness.motion import humanml3d as h
from harness.motion.clip import SMPL_TO_SIM
from harness.motion.humanml3d import SMPL_PELVIS_OFFSET, HumanML3DError, LoadResult, load_humanml3d
from harness.motion.kinematics import Kinematics
from harness.sim import rotations as rot
from harness.sim import skeleton as sk

C = SMPL_TO_SIM
MIRROR = np.diag([1.0, -1.0, 1.0])
L_KNEE, R_KNEE = sk.BODY_INDEX["L_Knee"], sk.BODY_INDEX["R_Knee"]
SMPL_L_KNEE = sk.SMPL_BODY_NAMES.index("L_Knee")
SMPL_R_SHOULDER = sk.SMPL_BODY_NAMES.index("R_Shoulder")


# ------------------------------------------------------------- analytic AMASS motions
def rx(a):
    a = np.asarray(a, dtype=float)
    return rot.axis_angle_to_mat(np.stack([a, 0 * a, 0 * a], -1))


def rz(a):
    a = np.asarray(a, dtype=float)
    return rot.axis_angle_to_mat(np.stack([0 * a, 0 * a, a], -1))


def walk_trans(t):  # KIT walk, 120 fps SMPL-H
    return np.stack([0.1 + 0.5 * t, -0.2 + 0.1 * t, 0.9 + 0 * t], -1)


def walk_yaw(t):
    return 0.2 + 0.3 * t


def walk_knee(t):
    return 0.2 + 0.1 * t


def jump_trans(t):  # Eyes_Japan, 120 fps SMPL-H, upright, zero joints
    return np.stack([1.0 + 0.2 * t, 0.3 * t, 0.95 + 0 * t], -1)


def turn_trans(t):  # KIT turn, 50 fps SMPL
    return np.stack([0.3 * t, 0.5 - 0.1 * t, 0.92 + 0 * t], -1)


def turn_yaw(t):  # crosses pi at t ~ 0.85 s: axis-angle / quaternion sign flips there
    return 2.8 + 0.4 * t


def turn_knee(t):
    return 0.1 + 0.2 * t


def smpl_body(t, yaw=None, knee=None):
    """(T, 24, 3) SMPL axis-angle: root Rz(yaw) Rx(pi/2) (SMPL y-up -> world z-up), L_Knee about x."""
    n = len(t)
    poses = np.zeros((n, 24, 3))
    root = rx(np.full(n, np.pi / 2))
    if yaw is not None:
        root = rz(yaw(t)) @ root
    poses[:, 0] = rot.mat_to_axis_angle(root)
    if knee is not None:
        poses[:, SMPL_L_KNEE, 0] = knee(t)
        poses[:, SMPL_R_SHOULDER] = [0.0, 0.0, -0.4]
    return poses


def smplh_file(fps, n, trans, **body):
    t = np.arange(n) / fps
    poses = np.full((n, 156), 0.5)  # finger joints: must be dropped
    poses[:, :66] = smpl_body(t, **body)[:, :22].reshape(n, 66)
    return {
        "poses": poses,
        "trans": trans(t),
        "mocap_framerate": np.array(float(fps)),
        "gender": np.array("male"),
    }


def smpl_file(fps, n, trans, rate_key="mocap_frame_rate", **body):
    t = np.arange(n) / fps
    return {"poses": smpl_body(t, **body).reshape(n, 72), "trans": trans(t), rate_key: np.array(float(fps))}


# ------------------------------------------------------------------ dataset writer
def write_dataset(root, *, texts, splits, index, amass):
    """Write a HumanML3D repository + AMASS tree in the real layout; returns (humanml3d_dir, amass_dir).

    texts: {id: [caption lines]} -> texts/<id>.txt; splits: {split: [ids]} -> train/val/test.txt
    (all three, empty when not given); index: [(source_path, start, end, new_name)] ->
    index.csv; amass: {path under amass_dir: {array name: array}} -> .npz files.
    """
    hdir, adir = root / "HumanML3D", root / "amass"
    (hdir / "texts").mkdir(parents=True)
    adir.mkdir()
    for name, lines in texts.items():
        (hdir / "texts" / f"{name}.txt").write_text("".join(line + "\n" for line in lines))
    for split in ("train", "val", "test"):
        (hdir / f"{split}.txt").write_text("".join(f"{i}\n" for i in splits.get(split, [])))
    with (hdir / "index.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["source_path", "start_frame", "end_frame", "new_name"])
        w.writerows(index)
    for rel, arrays in amass.items():
        path = adir / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **arrays)
    return hdir, adir


WALK = "KIT/3/walk_poses.npz"
JUMP = "Eyes_Japan_Dataset/hamada/jump-01_poses.npz"
TURN = "KIT/5/turn_poses.npz"

CAPTIONS_1 = [
    "a person walks forward slowly.#a/DET person/NOUN walk/VERB forward/ADV slowly/ADV#0.0#0.0",
    "someone walks ahead.#someone/PRON walk/VERB ahead/ADV#0.0#0.0",
    "a person kicks with the left leg.#a/DET person/NOUN kick/VERB with/ADP the/DET left/ADJ leg/NOUN#1.0#4.0",
    "a person waves the right hand.#a/DET person/NOUN wave/VERB the/DET right/ADJ hand/NOUN#2.5#5.0",
    "the person lifts the left knee.#the/DET person/NOUN lift/VERB the/DET left/ADJ knee/NOUN#1.0#4.0",
]
# HumanML3D ships the mirrored captions (same spans) in texts/M<id>.txt; worded differently
# here from mirror_caption(CAPTIONS_1) so that the tests see which ones are used
CAPTIONS_M1 = [
    "a person walks forward, slowly.#a/DET person/NOUN walk/VERB forward/ADV slowly/ADV#0.0#0.0",
    "someone walks ahead.#someone/PRON walk/VERB ahead/ADV#0.0#0.0",
    "a person kicks using the right leg.#a/DET person/NOUN kick/VERB use/VERB the/DET right/ADJ leg/NOUN#1.0#4.0",
    "a person waves the left hand.#a/DET person/NOUN wave/VERB the/DET left/ADJ hand/NOUN#2.5#5.0",
    "the person lifts the right knee.#the/DET person/NOUN lift/VERB the/DET right/ADJ knee/NOUN#1.0#4.0",
]


def standard_spec():
    return {
        "texts": {
            "000001": CAPTIONS_1,
            "M000001": CAPTIONS_M1,
            "000002": ["a person stands still.#a/DET person/NOUN stand/VERB still/ADV#0.0#0.0"],
            "000003": ["a person turns around to the left.#a/DET person/NOUN turn/VERB around/ADV#0.0#0.0"],
        },
        "splits": {"train": ["000001", "M000001", "000003"], "val": ["000002"], "test": ["M000003"]},
        "index": [
            ("./pose_data/KIT/3/walk_poses.npy", 10, 170, "000001.npy"),  # [0.5, 8.5) s
            ("./pose_data/Eyes_Japan_Dataset/hamada/jump-01_poses.npy", 20, 100, "000002.npy"),  # 3 s trim
            ("./pose_data/KIT/5/turn_poses.npy", 5, 105, "000003.npy"),  # [0.25, 5.25) s
        ],
        "amass": {
            WALK: smplh_file(120, 1200, walk_trans, yaw=walk_yaw, knee=walk_knee),
            JUMP: smplh_file(120, 1080, jump_trans),
            TURN: smpl_file(50, 400, turn_trans, yaw=turn_yaw, knee=turn_knee),
        },
    }


@pytest.fixture(scope="module")
def standard(tmp_path_factory, model):
    root = tmp_path_factory.mktemp("hml3d")
    hdir, adir = write_dataset(root, **standard_spec())
    result = load_humanml3d(hdir, adir, strict=True, progress=False, model=model)
    return result, {c.clip_id: c for c in result.clips}, adir


def first_frame_times(clip):
    return clip.params["amass_seconds"][0] + np.arange(clip.num_frames) / 30.0


# ------------------------------------------------------------------------ tests
def test_whole_clip_and_subclips(standard):
    result, clips, _ = standard
    assert isinstance(result, LoadResult) and result.skipped == []
    assert [c.clip_id for c in result.clips] == [
        "000001", "000001_0", "000001_1", "M000001", "M000001_0", "M000001_1", "000003", "000002", "M000003",
    ]  # fmt: skip
    whole, sub0, sub1 = clips["000001"], clips["000001_0"], clips["000001_1"]
    assert whole.captions == ["a person walks forward slowly.", "someone walks ahead."]
    assert sub0.captions == ["a person kicks with the left leg.", "the person lifts the left knee."]
    assert sub1.captions == ["a person waves the right hand."]
    for clip, seconds, span in ((whole, 8.0, [0.0, 0.0]), (sub0, 3.0, [1.0, 4.0]), (sub1, 2.5, [2.5, 5.0])):
        assert clip.fps == 30.0
        assert abs(clip.duration - seconds) <= 1 / 30 + 1e-9
        assert clip.params["span"] == span
        assert clip.source == "humanml3d" and clip.family == "" and clip.split == "train"
    assert whole.params["source_path"] == "./pose_data/KIT/3/walk_poses.npy"
    assert whole.params["amass_file"] == WALK
    assert (whole.params["start_frame"], whole.params["end_frame"], whole.params["amass_fps"]) == (
        10,
        170,
        120.0,
    )
    assert clips["000002"].split == "val" and clips["M000003"].split == "test"
    # sub-clip span [1, 4] s is relative to the clip, which starts at 10 / 20 = 0.5 s of the sequence
    np.testing.assert_allclose(sub0.root_pos[0, :2], walk_trans(1.5)[:2] + SMPL_PELVIS_OFFSET[:2], atol=1e-12)
    np.testing.assert_allclose(sub1.root_pos[0, :2], walk_trans(3.0)[:2] + SMPL_PELVIS_OFFSET[:2], atol=1e-12)
    json.dumps([c.meta() for c in result.clips])  # params are JSON-serialisable


def test_start_frame_at_20fps_and_eyes_japan_trim(standard):
    _, clips, _ = standard
    # KIT: no trim, start_frame 10 at 20 fps -> 0.5 s
    np.testing.assert_allclose(clips["000001"].root_pos[0, :2], walk_trans(0.5)[:2] + SMPL_PELVIS_OFFSET[:2])
    # Eyes_Japan: 3 s trim + start_frame 20 / 20 -> 4.0 s (1.0 s without the trim)
    jump = clips["000002"]
    np.testing.assert_allclose(jump.root_pos[0, :2], jump_trans(4.0)[:2] + SMPL_PELVIS_OFFSET[:2], atol=1e-12)
    assert abs(jump.duration - 4.0) <= 1 / 30 + 1e-9
    # the whole clip follows the source trajectory at 30 fps (z up to the grounding shift)
    t = 4.0 + np.arange(jump.num_frames) / 30
    np.testing.assert_allclose(
        jump.root_pos[:, :2], jump_trans(t)[:, :2] + SMPL_PELVIS_OFFSET[:2], atol=1e-12
    )
    dz = jump.root_pos[:, 2] - jump_trans(t)[:, 2]
    assert np.ptp(dz) < 1e-12


def test_120fps_is_strided(standard, model):
    _, clips, adir = standard
    clip = clips["000001"]
    assert clip.params["resampling"] == "stride" and clip.num_frames == 240
    src = np.load(adir / WALK)
    idx = 60 + 4 * np.arange(clip.num_frames)  # 0.5 s * 120 fps, every 4th frame
    # the pelvis is trans + offset whatever the root orientation (the root turns here)
    np.testing.assert_allclose(
        clip.root_pos[:, :2], src["trans"][idx, :2] + SMPL_PELVIS_OFFSET[:2], atol=1e-12
    )
    assert np.ptp(clip.root_pos[:, 2] - src["trans"][idx, 2]) < 1e-12
    t = idx / 120.0
    expected_root = rz(walk_yaw(t)) @ rx(np.full(len(t), np.pi / 2)) @ C.T
    np.testing.assert_allclose(clip.local_rotations()[:, 0], expected_root, atol=1e-9)
    np.testing.assert_allclose(clip.local_rotations()[:, L_KNEE], C @ rx(walk_knee(t)) @ C.T, atol=1e-9)
    # SMPL-H finger joints are dropped; SMPL's two hand joints are zero
    hands = clip.local_rotations()[:, [sk.BODY_INDEX["L_Hand"], sk.BODY_INDEX["R_Hand"]]]
    np.testing.assert_allclose(hands, np.broadcast_to(np.eye(3), hands.shape), atol=1e-12)


def test_50fps_is_interpolated(standard):
    _, clips, _ = standard
    clip = clips["000003"]
    assert clip.params["resampling"] == "interp" and clip.params["amass_fps"] == 50.0
    assert clip.num_frames == 150  # [0.25, 5.25) s
    t = 0.25 + np.arange(clip.num_frames) / 30  # between the 50 fps samples
    np.testing.assert_allclose(
        clip.root_pos[:, :2], turn_trans(t)[:, :2] + SMPL_PELVIS_OFFSET[:2], atol=1e-12
    )
    assert np.ptp(clip.root_pos[:, 2] - turn_trans(t)[:, 2]) < 1e-12
    # rotation about one axis with angle linear in time: slerp is exact, also across yaw = pi
    expected_root = rz(turn_yaw(t)) @ rx(np.full(len(t), np.pi / 2)) @ C.T
    np.testing.assert_allclose(clip.local_rotations()[:, 0], expected_root, atol=1e-9)
    np.testing.assert_allclose(clip.local_rotations()[:, L_KNEE], C @ rx(turn_knee(t)) @ C.T, atol=1e-9)
    assert (turn_yaw(t) < np.pi).any() and (turn_yaw(t) > np.pi).any()


def test_mirrored_ids(standard):
    _, clips, _ = standard
    for suffix in ("", "_0", "_1"):
        base, mir = clips["000001" + suffix], clips["M000001" + suffix]
        assert mir.params["mirrored"] is True and base.params["mirrored"] is False
        assert mir.params["span"] == base.params["span"] and mir.num_frames == base.num_frames
        np.testing.assert_allclose(mir.root_pos[:, 0], base.root_pos[:, 0], atol=1e-12)
        np.testing.assert_allclose(mir.root_pos[:, 1], -base.root_pos[:, 1], atol=1e-12)
        assert np.ptp(mir.root_pos[:, 2] - base.root_pos[:, 2]) < 1e-9  # each clip grounded on its own
        bl, ml = base.local_rotations(), mir.local_rotations()
        np.testing.assert_allclose(ml, MIRROR @ bl[:, sk.MIRROR_INDEX] @ MIRROR, atol=1e-9)
        # only the left knee bends in the source: the mirror bends the right one
        np.testing.assert_allclose(ml[:, R_KNEE], MIRROR @ bl[:, L_KNEE] @ MIRROR, atol=1e-9)
        assert not np.allclose(ml[:, R_KNEE], np.eye(3)) and np.allclose(ml[:, L_KNEE], np.eye(3))
    # captions come from texts/M000001.txt, grouped by span like the base
    assert clips["M000001"].captions == ["a person walks forward, slowly.", "someone walks ahead."]
    assert clips["M000001_0"].captions == [
        "a person kicks using the right leg.",
        "the person lifts the right knee.",
    ]
    assert clips["M000001_1"].captions == ["a person waves the left hand."]
    # no texts/M000003.txt: the base captions with side words swapped
    assert clips["M000003"].captions == ["a person turns around to the right."]


def test_smpl_root_maps_to_upright_simulator_root(standard):
    _, clips, _ = standard
    jump = clips["000002"]  # root axis-angle [pi/2, 0, 0], every joint zero
    mats = rot.quat_to_mat(jump.root_quat)
    np.testing.assert_allclose(
        mats[:, :, 2], np.broadcast_to([0.0, 0.0, 1.0], (jump.num_frames, 3)), atol=1e-12
    )
    heading = rot.heading_angle(jump.root_quat)
    np.testing.assert_allclose(mats, rot.yaw_mat(heading), atol=1e-12)  # identity up to yaw
    np.testing.assert_allclose(heading, -np.pi / 2, atol=1e-12)  # SMPL faces +z -> world -y
    local = jump.local_rotations()[:, 1:]
    np.testing.assert_allclose(local, np.broadcast_to(np.eye(3), local.shape), atol=1e-12)
    assert 0.85 < jump.root_pos[0, 2] < 1.0  # standing pelvis height after grounding


def test_grounding(standard, model):
    _, clips, _ = standard
    kin = Kinematics(model)
    for clip in clips.values():
        low = kin.lowest_point(*kin.forward(clip.root_pos, clip.local_rotations()))
        assert abs(low.min()) < 1e-9, clip.clip_id
        assert clip.params["ground_shift"] != 0.0


def test_each_amass_file_loaded_once(tmp_path, model, monkeypatch, capsys):
    hdir, adir = write_dataset(tmp_path, **standard_spec())
    calls = []
    real = h._load_amass

    def counting(path):
        calls.append(path.relative_to(adir).as_posix())
        return real(path)

    monkeypatch.setattr(h, "_load_amass", counting)
    result = load_humanml3d(hdir, adir, progress=False, model=model)
    assert len(result.clips) == 9
    assert sorted(calls) == sorted([WALK, JUMP, TURN])  # WALK serves 6 clips, TURN 2
    assert capsys.readouterr().err == ""  # progress=False: no bar


def test_splits_subset_and_missing_split_file(tmp_path, model):
    hdir, adir = write_dataset(tmp_path, **standard_spec())
    (hdir / "val.txt").unlink()
    result = load_humanml3d(hdir, adir, splits=("test",), progress=False, model=model)
    assert [c.clip_id for c in result.clips] == ["M000003"]
    with pytest.raises(HumanML3DError, match=r"val\.txt"):
        load_humanml3d(hdir, adir, progress=False, model=model)


def test_slerp():
    q0 = rot.mat_to_quat(rz(0.3))
    q1 = rot.mat_to_quat(rz(2.3))
    f = np.array([0.0, 0.25, 0.5, 1.0])
    for b in (q1, -q1):  # same rotation, opposite hemisphere
        out = h._slerp(np.broadcast_to(q0, (4, 4)), np.broadcast_to(b, (4, 4)), f)
        np.testing.assert_allclose(rot.quat_to_mat(out), rz(0.3 + 2.0 * f), atol=1e-12)
    same = h._slerp(q0, q0, np.array(0.7))
    np.testing.assert_allclose(same, q0, atol=1e-15)


# --------------------------------------------------------------------- bad inputs
def bad_spec():
    """The standard dataset plus one train id per kind of bad input."""
    spec = standard_spec()
    walk = "./pose_data/KIT/3/walk_poses.npy"
    good = "a person jumps.#a/DET person/NOUN jump/VERB#0.0#0.0"
    spec["texts"]["000004"] = [
        good,
        "broken line without any fields",  # 2: not 4 fields
        "a person hops.#a/DET person/NOUN hop/VERB#abc#2.0",  # 3: non-numeric
        "   #a/DET#0.0#0.0",  # 4: empty caption
        "a person sits.#a/DET person/NOUN sit/VERB#-1.0#2.0",  # 5: negative
        "a person runs.#a/DET person/NOUN run/VERB#4.0#3.0",  # 6: end before start
        "a person bows.#a/DET person/NOUN bow/VERB#0.5#1.0",  # a 0.5 s sub-clip: too short
    ]
    for i in range(5, 16):
        if i != 10:  # 000010 has no caption file
            spec["texts"][f"{i:06d}"] = [good]
    spec["splits"]["train"] += [f"{i:06d}" for i in range(4, 16)]
    nan = smplh_file(120, 600, walk_trans)
    nan["poses"][10, 5] = np.nan
    norate = smplh_file(120, 600, walk_trans)
    del norate["mocap_framerate"]
    zerorate = smplh_file(120, 600, walk_trans)
    zerorate["mocap_framerate"] = np.array(0.0)
    wide = smplh_file(120, 600, walk_trans)
    wide["poses"] = wide["poses"][:, :100]
    spec["amass"].update(
        {"KIT/6/nan_poses.npz": nan, "KIT/7/norate_poses.npz": norate,
         "KIT/8/zerorate_poses.npz": zerorate, "KIT/14/wide_poses.npz": wide}
    )  # fmt: skip
    spec["index"] += [
        (walk, 0, 100, "000004.npy"),
        ("./pose_data/KIT/9/gone_poses.npy", 0, 100, "000005.npy"),
        ("./pose_data/KIT/6/nan_poses.npy", 0, 100, "000006.npy"),
        ("./pose_data/KIT/7/norate_poses.npy", 0, 100, "000007.npy"),
        ("./pose_data/KIT/8/zerorate_poses.npy", 0, 100, "000008.npy"),
        ("./pose_data/humanact12/humanact12/P01G01R01F0001T0064A0101.npy", 0, 60, "000009.npy"),
        (walk, 0, 100, "000010.npy"),
        (walk, 0, 30, "000011.npy"),  # 1.5 s
        (walk, 0, 220, "000012.npy"),  # 11 s
        # 000013: no index row
        ("./pose_data/KIT/14/wide_poses.npy", 0, 100, "000014.npy"),
        (walk, "zero", 100, "000015.npy"),
    ]
    return spec


EXPECTED_COUNTS = {
    "malformed_caption": 5, "too_short": 2, "missing_amass": 1, "nan_pose": 1, "unknown_framerate": 2,
    "not_amass": 1, "missing_text": 1, "too_long": 1, "not_in_index": 1, "bad_pose_shape": 1,
    "malformed_index": 1,
}  # fmt: skip


def test_bad_inputs_are_skipped_and_counted(tmp_path, model):
    hdir, adir = write_dataset(tmp_path, **bad_spec())
    result = load_humanml3d(hdir, adir, progress=False, model=model)
    assert result.skipped_counts() == EXPECTED_COUNTS
    assert len(result.skipped) == sum(EXPECTED_COUNTS.values())
    for s in result.skipped:
        assert set(s) == {"item", "file", "line", "reason", "message"}
        assert s["file"] in s["message"]
        if s["line"] is not None:
            assert f"{s['file']}:{s['line']}" in s["message"]
    bad_lines = [s for s in result.skipped if s["reason"] == "malformed_caption"]
    assert [s["line"] for s in bad_lines] == [2, 3, 4, 5, 6]
    assert all(s["item"] == "000004" and s["file"].endswith("000004.txt") for s in bad_lines)
    by_reason = {s["reason"]: s for s in result.skipped}
    assert by_reason["missing_amass"]["file"].endswith("gone_poses.npz")
    assert by_reason["nan_pose"]["file"].endswith("nan_poses.npz")
    assert by_reason["bad_pose_shape"]["file"].endswith("wide_poses.npz")
    assert by_reason["missing_text"]["file"].endswith("000010.txt")
    assert by_reason["not_amass"]["item"] == "000009"
    assert by_reason["too_long"]["item"] == "000012"
    assert {s["item"] for s in result.skipped if s["reason"] == "too_short"} == {"000011", "000004_0"}
    assert {s["item"] for s in result.skipped if s["reason"] == "unknown_framerate"} == {"000007", "000008"}
    # the good lines of 000004 are still used; the good clips are untouched
    ids = [c.clip_id for c in result.clips]
    assert ids == [
        "000001", "000001_0", "000001_1", "M000001", "M000001_0", "M000001_1", "000003", "000004",
        "000002", "M000003",
    ]  # fmt: skip
    assert result.clips[ids.index("000004")].captions == ["a person jumps."]


STRICT_CASES = {
    "malformed_caption": ("000004", r"000004\.txt:2\b"),
    "missing_amass": ("000005", r"gone_poses\.npz"),
    "nan_pose": ("000006", r"nan_poses\.npz"),
    "unknown_framerate": ("000007", r"norate_poses\.npz"),
    "not_amass": ("000009", r"index\.csv:\d+"),
    "missing_text": ("000010", r"000010\.txt"),
    "too_short": ("000011", r"index\.csv:\d+.*< min_seconds"),
    "too_long": ("000012", r"index\.csv:\d+.*> max_seconds"),
    "not_in_index": ("000013", r"index\.csv"),
    "bad_pose_shape": ("000014", r"wide_poses\.npz"),
    "malformed_index": ("000015", r"index\.csv:\d+"),
}


@pytest.mark.parametrize("reason", sorted(STRICT_CASES))
def test_strict_raises_naming_the_file(tmp_path, model, reason):
    bad_id, pattern = STRICT_CASES[reason]
    spec = bad_spec()
    spec["splits"] = {"train": ["000001", bad_id]}
    hdir, adir = write_dataset(tmp_path, **spec)
    with pytest.raises(HumanML3DError, match=pattern) as info:
        load_humanml3d(hdir, adir, strict=True, progress=False, model=model)
    # non-strict: the same message, as a skipped item with that reason
    result = load_humanml3d(hdir, adir, progress=False, model=model)
    messages = [s["message"] for s in result.skipped if s["reason"] == reason]
    assert str(info.value) in messages
    assert re.search(pattern, messages[0])


def test_subclip_cut_at_clip_end_and_out_of_range(tmp_path, model):
    spec = standard_spec()
    spec["texts"]["000002"] += [
        "a person waits.#a/DET person/NOUN wait/VERB#1.5#9.0",  # clip is 4 s: cut to [1.5, 4)
        "a person leaves.#a/DET person/NOUN leave/VERB#5.0#6.0",  # starts after the clip ends
    ]
    hdir, adir = write_dataset(tmp_path, **spec)
    result = load_humanml3d(hdir, adir, splits=("val",), progress=False, model=model)
    clips = {c.clip_id: c for c in result.clips}
    assert sorted(clips) == ["000002", "000002_0"]
    cut = clips["000002_0"]
    assert cut.num_frames == 75 and cut.params["span"] == [1.5, 9.0]
    np.testing.assert_allclose(cut.root_pos[0, :2], jump_trans(5.5)[:2] + SMPL_PELVIS_OFFSET[:2], atol=1e-12)
    assert result.skipped_counts() == {"out_of_range": 1}
    (skip,) = result.skipped
    assert skip["item"] == "000002_1" and skip["line"] == 3 and skip["file"].endswith("000002.txt")
