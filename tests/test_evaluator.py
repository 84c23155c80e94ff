"""The contrastive evaluator end to end on a small dataset, `harness eval` on real physics
rollouts, and the bad-input cases."""

import json
import os
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
import torch

from evaluators.contrastive import EvaluatorConfig, info_nce
from evaluators.evaluator import Evaluator, EvaluatorError
from evaluators.training import train_evaluator
from harness.cli import main
from harness.data.episodes import Episode, finalize, load_dataset, write_episode
from harness.rollout.store import Rollout, RolloutError, load_rollouts, write_rollouts
from harness.sim.env import HumanoidEnv

# distinct activities, so that no two captions are near-duplicates of each other
VERBS = [
    "waves", "jumps", "kicks", "squats", "bows", "claps", "runs", "crawls", "spins", "hops",
    "dances", "boxes", "swims", "climbs", "throws", "catches", "stretches", "sits", "kneels", "lunges",
    "skips", "stomps", "shrugs", "points", "salutes", "juggles", "paddles", "rows", "skates", "sweeps",
    "digs", "hammers", "saws", "pushes", "pulls", "lifts", "carries", "drinks", "eats", "writes",
]  # fmt: skip
TINY = dict(latent=16, width=32, motion_layers=1, text_layers=1, heads=2, patch=4, max_frames=64,
            batch=32, epochs=25, lr=2e-3, warmup_steps=5, dropout=0.0, crop_min=0.9)  # fmt: skip


def _episode(rng, fam: int, k: int, split: str, signature: np.ndarray) -> Episode:
    frames = int(rng.integers(20, 41))
    t = np.arange(frames)[:, None] / 30.0
    states = signature[None] * np.sin(2 * np.pi * (0.5 + fam % 5 * 0.3) * t) + 0.1 * rng.normal(
        size=(frames, 358)
    )
    return Episode(
        episode_id=f"F{fam:02d}_{k}", clip_id=f"F{fam:02d}_{k}", split=split, family=f"fam{fam}",
        captions=[f"a person {VERBS[fam]}", f"someone {VERBS[fam]} for a while"], noisy=False, noise_std=0.0,
        success=True, gmpjpe_mm=10.0, max_error_mm=20.0, seconds=frames / 30,
        states=states.astype(np.float32), actions=np.zeros((frames, 69), np.float32),
        body_pos=rng.normal(size=(frames, 24, 3)).astype(np.float32),
        lowest=np.zeros(frames, np.float32), qpos=rng.normal(size=(frames, 76)).astype(np.float32),
    )  # fmt: skip


def make_dataset(root, seed=0, data_seed=None):
    """40 activities, each with its own state signature: 3 train, 1 val, 1 test episode."""
    rng = np.random.default_rng(seed)
    order = []
    for fam in range(len(VERBS)):
        signature = rng.normal(size=358)
        for k, split in enumerate(("train", "train", "train", "val", "test")):
            ep = _episode(rng, fam, k, split, signature)
            write_episode(root, ep)
            order.append(ep.episode_id)
    finalize(root, order, {"synthetic": True, "seed": data_seed if data_seed is not None else seed})
    return load_dataset(root)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("data") / "physgt")


@pytest.fixture(scope="module")
def trained(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("evaluator")
    summary = train_evaluator(dataset, out, EvaluatorConfig(**TINY), reps=5, progress=False)
    return out, summary


def test_info_nce_masks_near_duplicate_negatives():
    text = torch.nn.functional.normalize(torch.randn(4, 8), dim=-1)
    motion = text.clone()
    motion[1] = text[0]  # motion 1 looks exactly like text 0's motion
    none = torch.zeros(4, 4, dtype=torch.bool)
    masked = none.clone()
    masked[0, 1] = masked[1, 0] = True  # captions 0 and 1 are near-duplicates
    assert info_nce(text, motion, masked, 0.1) < info_nce(text, motion, none, 0.1)
    # every negative masked: each row is a one-way softmax over its positive
    assert info_nce(text, motion, ~torch.eye(4, dtype=torch.bool), 0.1) == pytest.approx(0.0, abs=1e-6)


def test_trained_evaluator_retrieves_and_writes_its_directory(trained, dataset):
    out, summary = trained
    assert (out / "evaluator.pt").is_file() and (out / "reference.npz").is_file()
    assert not (out / "last.pt").exists()
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["data_hash"] == dataset.data_hash
    test = summary["phys_gt_test"]
    for key in ("top1", "top2", "top3", "fid", "mm_dist", "diversity"):
        assert set(test[key]) == {"mean", "ci"}
    assert test["top1"]["mean"] <= test["top2"]["mean"] <= test["top3"]["mean"]
    assert test["top3"]["mean"] > 0.5  # chance is 3/32
    assert summary["random_pairing_top1"]["mean"] < 0.12  # chance is 1/32
    assert test["fid"]["mean"] == pytest.approx(0.0, abs=1e-6)  # Phys-GT against itself
    assert 0.0 < test["mm_dist"]["mean"] < 2.0  # distances between unit vectors
    ev = Evaluator.load(out)
    m = ev.embed_motions([dataset.states[:30], dataset.states[30:40]])
    t = ev.embed_texts(["a person waves", "a person waves", "someone jumps"])
    np.testing.assert_allclose(np.linalg.norm(m, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(t[0], t[1])
    assert summary["history"][summary["selected_epoch"] - 1]["score"] == max(
        h["score"] for h in summary["history"]
    )


def test_interrupted_training_resumes_to_the_same_weights(dataset, tmp_path):
    """SIGKILL after the first epochs, rerun: the same checkpoint as an uninterrupted run."""
    sets = [f"--set={k}={v}" for k, v in {**TINY, "epochs": 6}.items()]
    base = [
        sys.executable,
        "-m",
        "harness.cli",
        "train-evaluator",
        "--data",
        str(dataset.root),
        "--reps",
        "2",
        "--quiet",
        *sets,
    ]
    env = dict(os.environ, PYTHONPATH=os.getcwd(), OMP_NUM_THREADS="1")
    subprocess.run(
        base + ["--out", str(tmp_path / "ref")], check=True, env=env, timeout=300, capture_output=True
    )
    proc = subprocess.Popen(
        base + ["--out", str(tmp_path / "cut")], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.time() + 240
    while not (tmp_path / "cut" / "last.pt").exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (tmp_path / "cut" / "evaluator.pt").exists(), "the run finished before it was killed"
    subprocess.run(
        base + ["--out", str(tmp_path / "cut")], check=True, env=env, timeout=300, capture_output=True
    )
    a = torch.load(tmp_path / "ref" / "evaluator.pt", weights_only=False)
    b = torch.load(tmp_path / "cut" / "evaluator.pt", weights_only=False)
    assert a["epoch"] == b["epoch"]
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)


def _physics_rollouts(n: int, frames: int, reps: int = 1) -> list[Rollout]:
    """Real rollouts: n envs hold the neutral PD targets from the neutral pose."""
    env = HumanoidEnv(n)
    out = []
    for rep in range(reps):
        states, pos, qpos = [env.reset()], [env.body_positions()], [env.qpos.copy()]
        for _ in range(frames - 1):
            states.append(env.step(np.tile(env.neutral_action, (n, 1))).states)
            pos.append(env.body_positions())
            qpos.append(env.qpos.copy())
        s, p, q = (np.stack(x, 1) for x in (states, pos, qpos))
        out += [Rollout(caption=f"a person {VERBS[i % len(VERBS)]}", states=s[i], body_pos=p[i], qpos=q[i],
                        rep=rep, item=i) for i in range(n)]  # fmt: skip
    return out


@pytest.fixture(scope="module")
def rollouts(dataset, tmp_path_factory):
    root = tmp_path_factory.mktemp("rollouts")
    write_rollouts(
        root, _physics_rollouts(32, 12, reps=2), {"method": "hold_neutral", "data_hash": dataset.data_hash}
    )
    return root


def test_eval_cli_writes_t2m_and_physics(rollouts, trained, capsys):
    out, _ = trained
    assert main(["eval", "--rollouts", str(rollouts), "--evaluator", str(out), "--quiet"]) == 0
    summary = json.loads((rollouts / "summary.json").read_text())
    assert summary["method"] == "hold_neutral" and summary["comparable"] is True
    assert summary["metrics"]["reps"] == 2 and summary["metrics"]["pairs_per_rep"] == 32
    assert summary["fall_rate"] == 0.0 and summary["rollouts"] == 64
    assert summary["fall_rate_by_family"] == {"": 0.0}  # these rollouts answer no library clip
    # standing still on the floor: no floating beyond the tolerance, no jerk to speak of
    assert summary["physics"]["floating_mm"]["mean"] < 1.0
    assert summary["physics"]["max_penetration_mm"]["mean"] < 5.0
    assert summary["physics"]["jerk_mm_per_frame3"]["mean"] < 1.0
    assert "| top1 |" in (rollouts / "metrics.md").read_text()
    # without an evaluator: physics only
    assert main(["eval", "--rollouts", str(rollouts), "--out", str(rollouts / "phys"), "--quiet"]) == 0
    assert "metrics" not in json.loads((rollouts / "phys" / "summary.json").read_text())


def test_eval_warns_when_the_evaluator_saw_other_data(rollouts, trained, tmp_path):
    out, _ = trained
    rs = load_rollouts(rollouts)
    write_rollouts(tmp_path, _physics_rollouts(32, 4), {**rs.manifest, "data_hash": "0123456789abcdef"})
    ev = Evaluator.load(out)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert not ev.check_data_hash("0123456789abcdef", "rollouts")
    assert "NOT comparable" in str(caught[0].message)
    assert main(["eval", "--rollouts", str(tmp_path), "--evaluator", str(out), "--quiet"]) == 0
    assert json.loads((tmp_path / "summary.json").read_text())["comparable"] is False
    assert "not comparable" in (tmp_path / "metrics.md").read_text()


def _exit_code(argv) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return exc.value.code


def test_bad_rollouts_are_refused_with_a_clear_message(trained, tmp_path, capsys):
    out, _ = trained
    good = _physics_rollouts(31, 3)
    bad = Rollout(caption="x", states=good[0].states[:, :357], body_pos=good[0].body_pos, qpos=good[0].qpos)
    with pytest.raises(RolloutError, match="rollout 1: states has shape .*357"):
        write_rollouts(tmp_path / "a", [good[0], bad], {})
    nan = good[0].states.copy()
    nan[1, 5] = np.nan
    with pytest.raises(RolloutError, match="NaN"):
        write_rollouts(
            tmp_path / "a",
            [Rollout(caption="x", states=nan, body_pos=good[0].body_pos, qpos=good[0].qpos)],
            {},
        )
    # fewer rollouts than one R-Precision batch
    write_rollouts(tmp_path / "few", good, {"method": "m"})
    assert _exit_code(["eval", "--rollouts", str(tmp_path / "few"), "--evaluator", str(out), "--quiet"]) == 2
    assert "31 rollouts, fewer than one R-Precision batch of 32" in capsys.readouterr().err
    # a truncated array file and a missing directory
    np.save(tmp_path / "few" / "states.npy", np.zeros((3, 358), np.float32))
    with pytest.raises(RolloutError, match="states.npy: does not match"):
        load_rollouts(tmp_path / "few")
    with pytest.raises(RolloutError, match="not a rollout directory"):
        load_rollouts(tmp_path / "nothing")
    with pytest.raises(EvaluatorError, match="not a trained evaluator"):
        Evaluator.load(tmp_path)
    with pytest.raises(EvaluatorError, match=r"rollout 0: states have shape \(3, 357\)"):
        Evaluator.load(out).embed_motions([good[0].states[:, :357]])


def test_train_evaluator_refuses_bad_config_and_small_splits(dataset, tmp_path, capsys):
    assert (
        _exit_code(
            ["train-evaluator", "--data", str(dataset.root), "--out", str(tmp_path), "--set", "widht=3"]
        )
        == 2
    )
    assert "unknown EvaluatorConfig field(s) ['widht']" in capsys.readouterr().err
    assert (
        _exit_code(
            ["train-evaluator", "--data", str(dataset.root), "--out", str(tmp_path), "--set", "width=33"]
        )
        == 2
    )
    assert "not divisible by heads" in capsys.readouterr().err
    small = tmp_path / "small"
    rng = np.random.default_rng(0)
    order = []
    for fam in range(20):
        for k, split in enumerate(("train", "train", "train", "train", "val", "test")):
            ep = _episode(rng, fam, k, split, rng.normal(size=358))
            write_episode(small, ep)
            order.append(ep.episode_id)
    finalize(small, order, {})
    with pytest.raises(
        ValueError, match="the val split has 20 Phys-GT episodes, fewer than one R-Precision batch"
    ):
        train_evaluator(load_dataset(small), tmp_path / "ev", EvaluatorConfig(**TINY), progress=False)


def _standing_episode(episode_id: str, split: str, family: str, noisy: bool, drift: float) -> Episode:
    """An episode of real standing physics, translated by ``drift`` m per frame along x."""
    rollout = _physics_rollouts(1, 12)[0]
    shift = drift * np.arange(12, dtype=np.float32)
    body_pos, qpos = rollout.body_pos.copy(), rollout.qpos.copy()
    body_pos[:, :, 0] += shift[:, None]
    qpos[:, 0] += shift
    env_lowest = np.zeros(12, np.float32)
    return Episode(
        episode_id=episode_id, clip_id=episode_id.rsplit("_", 1)[0], split=split, family=family,
        captions=["a person stands"], noisy=noisy, noise_std=0.01 if noisy else 0.0, success=True,
        gmpjpe_mm=1.0, max_error_mm=2.0, seconds=0.4, states=rollout.states,
        actions=np.zeros((12, 69), np.float32), body_pos=body_pos, lowest=env_lowest, qpos=qpos,
    )  # fmt: skip


def test_eval_physgt_row_measures_clean_successful_episodes_of_the_split(tmp_path, capsys):
    root = tmp_path / "physgt"
    episodes = [
        _standing_episode("A_0", "test", "stand", False, 0.0),
        _standing_episode("B_0", "test", "walk", False, 0.01),  # 0.3 m/s
        _standing_episode("B_1", "test", "walk", True, 0.1),  # noisy: not Phys-GT
        _standing_episode("C_0", "train", "walk", False, 0.1),  # another split
    ]
    for ep in episodes:
        write_episode(root, ep)
    finalize(root, [ep.episode_id for ep in episodes], {"synthetic": True})
    assert main(["eval", "--physgt", str(root), "--split", "test", "--quiet"]) == 0
    summary = json.loads((root / "physics_test" / "summary.json").read_text())
    assert summary["method"] == "phys-gt" and summary["rollouts"] == 2 and summary["fall_rate"] == 0.0
    speeds = summary["root_speed_by_family"]
    assert set(speeds) == {"stand", "walk"}
    assert speeds["stand"] < 0.03  # the pelvis only settles after the reset
    assert speeds["walk"] == pytest.approx(0.3, abs=0.03)
    mean = summary["physics"]["root_speed_m_s"]["mean"]
    assert mean == pytest.approx((speeds["stand"] + speeds["walk"]) / 2)
    assert summary["physics"]["max_penetration_mm"]["mean"] < 5.0  # real contact with the floor
    assert "| root_speed_m_s |" in (root / "physics_test" / "metrics.md").read_text()
    # physics only: an evaluator has nothing to score here, and the val split has no episode
    assert _exit_code(["eval", "--physgt", str(root), "--evaluator", str(tmp_path)]) == 2
    assert "--physgt computes physics metrics only" in capsys.readouterr().err
    assert _exit_code(["eval", "--physgt", str(root), "--split", "val", "--quiet"]) == 2
    assert "no successful clean episodes in the val split" in capsys.readouterr().err


def test_kernel_check_finds_the_stored_embeddings_again_and_a_changed_bit(trained, dataset, tmp_path):
    import shutil

    from studies.kernel_check import check
    from studies.kernel_check import main as kernel_check

    out, _ = trained
    res = check(dataset.root, out)
    assert res["identical"] and res["max_abs_diff"] == 0.0 and res["data_hash"] == dataset.data_hash
    moved = tmp_path / "ev"
    shutil.copytree(out, moved)
    with np.load(moved / "reference.npz") as z:
        motion, ids = z["motion"].copy(), z["episode_id"]
    motion[0, 0] = np.nextafter(motion[0, 0], np.inf)  # one bit of one embedding
    np.savez(moved / "reference.npz", motion=motion, episode_id=ids)
    res = check(dataset.root, moved)
    assert not res["identical"] and 0 < res["max_abs_diff"] < 1e-12
    assert (
        kernel_check(
            ["--data", str(dataset.root), "--evaluator", str(out), "--out", str(tmp_path / "k.json")]
        )
        == 0
    )
    rec = json.loads((tmp_path / "k.json").read_text())
    assert rec["identical"] and rec["provenance"]["numerics"]["kernel_pins"]
    other = make_dataset(tmp_path / "other", seed=1)
    with pytest.raises(ValueError, match="data hash"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check(other.root, out)
