"""The train split's noisier episodes (``harness collect --noisy-train K --noise-train-std S``):
recovery data under a larger noise while the val and test episodes, what every method is
judged on, stay as they were."""

import json

import numpy as np
import pytest

from harness.cli import main
from harness.data.episodes import load_dataset
from harness.expert.collect import CollectConfig, episode_plan, noise_train_index
from harness.motion.store import load_library
from tests.test_expert import tiny_library  # noqa: F401 (a fixture)


def test_only_train_clips_get_them_and_a_config_without_them_is_unchanged(tiny_library):  # noqa: F811
    clips = load_library(tiny_library)
    train = next(c for c in clips if c.split == "train")
    held = next(c for c in clips if c.split != "train")
    cfg = CollectConfig(noisy=1, noisy_train=2, noise_train_std=0.03)
    plan = episode_plan(train, cfg)
    assert [e for e, _, _ in plan][-2:] == [f"{train.clip_id}_n1", f"{train.clip_id}_n2"]
    assert [noise_train_index(e) for e, _, _ in plan] == [None, None, 1, 2] and all(n for _, n, _ in plan[1:])
    assert all(noise_train_index(e) is None for e, _, _ in episode_plan(held, cfg))
    assert "noisy_train" not in CollectConfig().to_dict()
    assert CollectConfig(noisy_train=1, noise_train_std=0.03).to_dict()["noise_train_std"] == 0.03


def test_collect_adds_them_onto_a_base_and_the_bars_stay_the_bases(tiny_library, tmp_path, capsys):  # noqa: F811
    common = ["--motions", str(tiny_library), "--clips", "6", "--noisy", "1", "--workers", "1", "--quiet"]
    base, more, fresh = tmp_path / "base", tmp_path / "more", tmp_path / "fresh"
    assert main(["collect", *common, "--out", str(base)]) == 0
    extra = ["--noisy-train", "1", "--noise-train-std", "0.03"]
    assert main(["collect", *common, "--out", str(more), "--base", str(base), *extra]) == 0
    old, data = load_dataset(base), load_dataset(more)
    eps = data.episodes
    added = eps[eps["episode_id"].map(lambda e: noise_train_index(e) is not None)]
    n_train = int((old.episodes["split"] == "train").sum() / 2)  # clips: a clean and a noisy episode each
    assert len(added) == n_train > 0 and set(added["split"]) == {"train"}
    assert bool(added["noisy"].all()) and set(added["noise_std"]) == {0.03}
    # every other episode is the base's, with the base's noise
    rest = eps[~eps.index.isin(added.index)].set_index("episode_id")
    assert set(rest.index) == set(old.episodes["episode_id"])
    assert set(rest.loc[rest["noisy"], "noise_std"]) == {0.01}
    summary, before = (json.loads((d / "summary.json").read_text()) for d in (more, base))
    assert summary["noise_train_episodes"] == n_train and summary["noise_train_std"] == 0.03
    assert 0.0 <= summary["noise_train_success_rate"] <= 1.0
    for key in ("episodes", "success_rate", "clean_success_rate", "gmpjpe_mm"):  # the Phys-GT bars
        assert summary[key] == before[key], key
    # the larger noise is what the episode executed: its rows differ from the same clip's 0.01 one
    ok = set(eps.loc[eps["success"], "episode_id"])
    pairs = [
        (e, f"{c}_1")
        for e, c in zip(added["episode_id"], added["clip_id"], strict=True)
        if e in ok and f"{c}_1" in ok
    ]
    assert pairs  # the expert holds 0.03 on some clips
    a, b = pairs[0]
    assert not np.array_equal(data.states[data.episode_rows(a)], data.states[data.episode_rows(b)])
    # linked base + the new episodes = the same dataset as collecting every episode again
    assert main(["collect", *common, "--out", str(fresh), *extra]) == 0
    assert load_dataset(fresh).data_hash == data.data_hash
    for bad, message in ((["--noisy-train", "1"], "needs --noise-train-std > 0"),
                         (["--noise-train-std", "0.03"], "without --noisy-train K"),
                         (["--noisy-train", "-1"], "--noisy-train must be >= 0")):  # fmt: skip
        with pytest.raises(SystemExit):
            main(["collect", *common, "--out", str(tmp_path / "bad"), *bad])
        assert message in capsys.readouterr().err
