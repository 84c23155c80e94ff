import pickle
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from harness.data import episodes as E
from harness.data.episodes import (
    Episode,
    LoadError,
    done_episodes,
    episode_path,
    finalize,
    load_dataset,
    read_episode,
    write_episode,
)
from harness.data.windows import WindowDataset, WindowSpec, normalizer, whole_sequences

CONST_STATE_DIM, CONST_ACTION_DIM = 7, 3
SPLIT_SHIFT = {"train": 0.0, "val": 3.0, "test": -4.0}  # so that stats over all splits would differ


def make_episode(rng, clip: int, variant: int, split: str, frames: int, success=True, n_captions=3):
    t = np.arange(frames, dtype=np.float64)[:, None]
    states = SPLIT_SHIFT[split] + rng.normal(0, 1, 358) + 0.05 * t * rng.normal(0, 1, 358)
    states = states + 0.01 * rng.normal(0, 1, (frames, 358))
    states[:, CONST_STATE_DIM] = 0.25
    actions = rng.uniform(0.2, 1.5, 69) * np.sin(0.3 * t + rng.uniform(0, 6, 69))
    actions[:, CONST_ACTION_DIM] = 0.5
    body_pos = rng.normal(0, 1, (frames, 24, 3))
    return Episode(
        episode_id=f"C{clip:03d}_{variant}", clip_id=f"C{clip:03d}", split=split, family=f"fam{clip % 3}",
        captions=[f"clip {clip} caption {j}" for j in range(n_captions)], noisy=variant == 1,
        noise_std=0.05 * variant, success=success, gmpjpe_mm=float(rng.uniform(10, 60)),
        max_error_mm=float(rng.uniform(60, 500)), seconds=frames / 30.0,
        states=states.astype(np.float32), actions=actions.astype(np.float32),
        body_pos=body_pos.astype(np.float32), lowest=rng.uniform(-0.01, 0.05, frames).astype(np.float32),
        qpos=rng.normal(0, 1, (frames, 76)).astype(np.float32),
        extra={"seed": clip * 10 + variant, "expert": {"name": "synthetic"}},
    )  # fmt: skip


def make_episodes(seed=0) -> list[Episode]:
    rng = np.random.default_rng(seed)
    splits = ["train", "train", "train", "val", "test", "test"]
    frames = [[9, 14], [11, 6], [20, 5], [7, 1], [12, 8], [10, 4]]
    failed = {"C001_1", "C004_0"}
    eps = []
    for clip, split in enumerate(splits):
        for variant in (0, 1):
            eps.append(
                make_episode(
                    rng,
                    clip,
                    variant,
                    split,
                    frames[clip][variant],
                    success=f"C{clip:03d}_{variant}" not in failed,
                    n_captions=1 + clip % 3,
                )  # fmt: skip
            )
    return eps


EPISODES = make_episodes()
ORDER = [ep.episode_id for ep in EPISODES]
BY_ID = {ep.episode_id: ep for ep in EPISODES}
MANIFEST = {"name": "synthetic", "config": {"seed": 0}}


def collect(root, eps=EPISODES):
    for ep in eps:
        write_episode(root, ep)
    return finalize(root, ORDER, MANIFEST)


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("physgt")
    collect(root)
    return root


@pytest.fixture(scope="module")
def data(dataset_dir):
    return load_dataset(dataset_dir)


def _data_files(root):
    return {name: (root / name).read_bytes() for name in E.DATA_FILES}


# ------------------------------------------------------------------ episode files


def test_episode_round_trip(tmp_path):
    ep = EPISODES[0]
    path = write_episode(tmp_path, ep)
    assert path == tmp_path / "episodes" / "C000_0.npz"
    back = read_episode(path)
    for name in ("episode_id", "clip_id", "split", "family", "captions", "noisy", "noise_std", "success"):
        assert getattr(back, name) == getattr(ep, name), name
    for name in ("gmpjpe_mm", "max_error_mm", "seconds", "extra"):
        assert getattr(back, name) == getattr(ep, name), name
    for name in ("states", "actions", "body_pos", "lowest", "qpos"):
        assert getattr(back, name).dtype == np.float32
        np.testing.assert_array_equal(getattr(back, name), getattr(ep, name))
    # float64 input is stored as float32; bad input is refused, naming the field
    ep64 = Episode(**{**ep.__dict__, "episode_id": "X_0", "states": ep.states.astype(np.float64)})
    assert read_episode(write_episode(tmp_path, ep64)).states.dtype == np.float32
    with pytest.raises(ValueError, match="actions"):
        write_episode(tmp_path, Episode(**{**ep.__dict__, "actions": ep.actions[:, :68]}))
    bad = ep.states.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="states.*NaN"):
        write_episode(tmp_path, Episode(**{**ep.__dict__, "states": bad}))
    with pytest.raises(ValueError, match="split"):
        write_episode(tmp_path, Episode(**{**ep.__dict__, "split": "training"}))


def test_truncated_episode_file_is_named(tmp_path):
    path = write_episode(tmp_path, EPISODES[1])
    blob = path.read_bytes()
    path.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(LoadError, match="C000_1.npz"):
        read_episode(path)


def test_done_episodes_ignores_and_removes_stale_tmp(tmp_path):
    assert done_episodes(tmp_path) == set()
    for ep in EPISODES[:3]:
        write_episode(tmp_path, ep)
    ep_dir = tmp_path / "episodes"
    stale = ep_dir / ".C001_1.npz.0123abcd.tmp"
    stale.write_bytes(b"half an episode")
    corrupt = episode_path(tmp_path, "C009_0")
    corrupt.write_bytes(b"PK\x03\x04 not really a zip")
    assert done_episodes(tmp_path) == {"C000_0", "C000_1", "C001_0"}
    assert not stale.exists()
    assert sorted(p.name for p in ep_dir.iterdir() if p.name.endswith(".tmp")) == []


# ------------------------------------------------------------------ finalize


def test_failed_episodes_in_table_not_in_arrays(data):
    table = data.episodes
    assert list(table["episode_id"]) == ORDER
    ok = [ep for ep in EPISODES if ep.success]
    assert data.states.shape == (sum(ep.frames for ep in ok), 358)
    assert data.actions.shape == (len(data.states), 69) and data.body_pos.shape == (len(data.states), 24, 3)
    assert data.lowest.shape == (len(data.states),) and isinstance(data.states, np.memmap)
    assert data.manifest["rows"] == len(data.states) and data.manifest["episodes"] == len(EPISODES)
    for row in table.itertuples():
        ep = BY_ID[row.episode_id]
        assert row.frames == ep.frames and list(row.captions) == ep.captions and row.noisy == ep.noisy
        assert E.json.loads(row.extra) == ep.extra
        if not ep.success:
            assert (row.row_offset, row.row_count, row.success) == (-1, 0, False)
            with pytest.raises(ValueError, match="failed"):
                data.episode_rows(row.episode_id)
            continue
        rows = data.episode_rows(row.episode_id)
        assert rows.stop - rows.start == ep.frames == row.row_count
        np.testing.assert_array_equal(data.states[rows], ep.states)
        np.testing.assert_array_equal(data.actions[rows], ep.actions)
        np.testing.assert_array_equal(data.body_pos[rows], ep.body_pos)
        np.testing.assert_array_equal(data.lowest[rows], ep.lowest)
        np.testing.assert_array_equal(data.qpos[rows], ep.qpos)
    train = data.split_episodes("train")
    assert list(train["episode_id"]) == ["C000_0", "C000_1", "C001_0", "C002_0", "C002_1"]
    assert list(data.split_episodes("train", clean_only=True)["episode_id"]) == ["C000_0", "C001_0", "C002_0"]
    assert list(data.split_episodes("test")["episode_id"]) == ["C004_1", "C005_0", "C005_1"]


def test_stats_on_successful_train_episodes_only(data):
    train = [ep for ep in EPISODES if ep.success and ep.split == "train"]
    s = np.concatenate([ep.states for ep in train]).astype(np.float64)
    a = np.concatenate([ep.actions for ep in train]).astype(np.float64)
    st = data.stats
    assert st["rows"] == len(s) and st["episodes"] == len(train) and st["split"] == "train"
    np.testing.assert_allclose(st["state_mean"], s.mean(0), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(st["state_std"], np.maximum(s.std(0), 1e-6), rtol=1e-9, atol=1e-12)
    assert st["state_std"][CONST_STATE_DIM] == 1e-6
    np.testing.assert_array_equal(st["action_min"], a.min(0))
    np.testing.assert_array_equal(st["action_max"], a.max(0))
    np.testing.assert_allclose(st["action_mean"], a.mean(0), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(st["action_std"], np.maximum(a.std(0), 1e-6), rtol=1e-9, atol=1e-12)
    everything = np.asarray(data.states, dtype=np.float64)
    assert not np.allclose(st["state_mean"], everything.mean(0), atol=0.1)  # val/test were left out


def test_finalize_is_deterministic(dataset_dir, data, tmp_path):
    before = _data_files(dataset_dir)
    again = finalize(dataset_dir, ORDER, MANIFEST)
    assert again["data_hash"] == data.data_hash and _data_files(dataset_dir) == before
    # another directory, the episodes written afresh (the .npz bytes differ: zip timestamps)
    other = collect(tmp_path / "other")
    assert other["data_hash"] == data.data_hash and _data_files(tmp_path / "other") == before
    assert other["files"] == data.manifest["files"] and other["name"] == "synthetic"


def test_interrupted_collection_gives_the_same_dataset(data, tmp_path, monkeypatch):
    root = tmp_path / "resumed"
    for ep in EPISODES[: len(EPISODES) // 2]:
        write_episode(root, ep)
    (root / "episodes" / f".{EPISODES[6].episode_id}.npz.deadbeef.tmp").write_bytes(b"\0" * 100)  # crash
    with pytest.raises(LoadError, match="not a dataset.*harness collect"):
        load_dataset(root)
    done = done_episodes(root)
    assert done == set(ORDER[: len(ORDER) // 2])
    for ep in EPISODES:
        if ep.episode_id not in done:
            write_episode(root, ep)

    def crash(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(E, "_write_table", crash)  # a crash in the middle of finalize
    with pytest.raises(KeyboardInterrupt):
        finalize(root, ORDER, MANIFEST)
    assert not (root / "manifest.json").exists()
    monkeypatch.undo()
    assert finalize(root, ORDER, MANIFEST)["data_hash"] == data.data_hash
    assert load_dataset(root).data_hash == data.data_hash
    assert not [p for p in root.rglob("*.tmp")]


@pytest.fixture
def copy_of(dataset_dir, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(dataset_dir, dst)
    return dst


def test_truncated_array_is_named(copy_of):
    path = copy_of / "states.npy"
    blob = path.read_bytes()
    path.write_bytes(blob[: len(blob) - 1000])
    with pytest.raises(LoadError, match="states.npy.*does not match"):
        load_dataset(copy_of)
    with pytest.raises(LoadError, match="states.npy"):
        load_dataset(copy_of, verify=False)


def test_modified_table_is_named(copy_of):
    table = pq.read_table(copy_of / "episodes.parquet").to_pandas()
    table.loc[2, "row_count"] += 1
    table.to_parquet(copy_of / "episodes.parquet", index=False)
    with pytest.raises(LoadError, match="episodes.parquet.*does not match"):
        load_dataset(copy_of)
    with pytest.raises(LoadError, match="episodes.parquet"):
        load_dataset(copy_of, verify=False)


def test_missing_files_are_named(copy_of):
    (copy_of / "lowest.npy").unlink()
    with pytest.raises(LoadError, match="lowest.npy.*missing"):
        load_dataset(copy_of)
    (copy_of / "manifest.json").unlink()
    with pytest.raises(LoadError, match="not a dataset.*harness collect"):
        load_dataset(copy_of)


def test_missing_episode_in_order_is_named(copy_of):
    with pytest.raises(LoadError, match="NOPE_0"):
        finalize(copy_of, [*ORDER, "NOPE_0"], MANIFEST)
    with pytest.raises(LoadError, match="repeated.*C000_0"):
        finalize(copy_of, [*ORDER, "C000_0"], MANIFEST)
    load_dataset(copy_of)  # refused before anything was touched


def test_dataset_pickles_without_copying_arrays(data):
    blob = pickle.dumps(data)
    assert len(blob) < data.states.nbytes
    back = pickle.loads(blob)
    assert isinstance(back.states, np.memmap) and back.data_hash == data.data_hash
    np.testing.assert_array_equal(back.actions, data.actions)


# ------------------------------------------------------------------ windows


def _train(data):
    return [BY_ID[i] for i in data.split_episodes("train")["episode_id"]]


def test_window_count_and_index(data):
    train = _train(data)
    ds = WindowDataset(data, "train")
    assert len(ds) == sum(ep.frames for ep in train)
    strided = WindowDataset(data, "train", WindowSpec(stride=3))
    assert len(strided) == sum(-(-ep.frames // 3) for ep in train)
    assert set(strided.win_t.tolist()) <= set(range(0, 20, 3))
    clean = WindowDataset(data, "train", clean_only=True)
    assert len(clean) == sum(ep.frames for ep in train if not ep.noisy)
    assert len(WindowDataset(data, "val")) == 7 + 1


def test_window_padding_raw(data):
    spec = WindowSpec(history=5, future=4, action_chunk=4)
    ds = WindowDataset(data, "train", spec, normalize=False)
    ep, row = BY_ID["C001_0"], data.episode_index("C001_0")  # 11 frames
    items = {int(ds.win_t[i]): ds[i] for i in np.flatnonzero(ds.win_episode == row)}
    assert sorted(items) == list(range(ep.frames))
    first = items[0]
    assert first["episode"] == row and first["t"] == 0 and first["history"].dtype == torch.float32
    np.testing.assert_array_equal(first["history"].numpy(), np.repeat(ep.states[:1], 5, axis=0))
    assert first["history_mask"].tolist() == [False] * 4 + [True]
    np.testing.assert_array_equal(first["future"].numpy(), ep.states[1:5])
    mid = items[6]
    np.testing.assert_array_equal(mid["history"].numpy(), ep.states[2:7])
    np.testing.assert_array_equal(mid["future"].numpy(), ep.states[7:11])
    np.testing.assert_array_equal(mid["actions"].numpy(), ep.actions[6:10])
    assert mid["history_mask"].all() and mid["future_mask"].all() and mid["action_mask"].all()
    near_end = items[9]
    np.testing.assert_array_equal(near_end["future"].numpy(), ep.states[[10, 10, 10, 10]])
    assert near_end["future_mask"].tolist() == [True, False, False, False]
    np.testing.assert_array_equal(near_end["actions"].numpy(), ep.actions[[9, 10, 10, 10]])
    assert near_end["action_mask"].tolist() == [True, True, False, False]
    assert not items[10]["future_mask"].any()
    one = WindowDataset(data, "val", spec, normalize=False)  # C003_1 has a single frame
    item = one[len(one) - 1]
    np.testing.assert_array_equal(item["history"].numpy(), np.repeat(BY_ID["C003_1"].states, 5, axis=0))
    assert (
        item["history_mask"].sum() == 1 and not item["future_mask"].any() and item["action_mask"].sum() == 1
    )


def test_normalisation_and_inverse(data):
    norm = normalizer(data)
    raw = WindowDataset(data, "train", normalize=False)
    ds = WindowDataset(data, "train")
    for i in (0, 17, len(ds) - 1):
        a, b = raw[i], ds[i]
        np.testing.assert_allclose(
            b["history"].numpy(), norm.norm_state(a["history"].numpy()), rtol=0, atol=0
        )
        np.testing.assert_allclose(
            norm.denorm_state(b["history"].numpy()), a["history"].numpy(), rtol=1e-6, atol=1e-6
        )
        np.testing.assert_allclose(
            norm.denorm_action(b["actions"]).numpy(), a["actions"].numpy(), rtol=1e-6, atol=1e-6
        )
    train = _train(data)
    s = np.concatenate([ep.states for ep in train])
    a = np.concatenate([ep.actions for ep in train])
    na = norm.norm_action(a)
    assert na.dtype == np.float32 and na.min() >= -1 - 1e-6 and na.max() <= 1 + 1e-6
    np.testing.assert_allclose(na.min(0)[[0, 10, 50]], -1, atol=1e-6)
    assert np.all(na[:, CONST_ACTION_DIM] == 0)  # zero range guarded
    ns = norm.norm_state(s.astype(np.float64))
    np.testing.assert_allclose(ns.mean(0)[:5], 0, atol=1e-9)
    for x, f, g in ((s, norm.norm_state, norm.denorm_state), (a, norm.norm_action, norm.denorm_action)):
        np.testing.assert_allclose(g(f(x)), x, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(g(f(x.astype(np.float64))), x, rtol=1e-12, atol=1e-12)
        t = torch.from_numpy(x)
        assert torch.allclose(g(f(t)), t, rtol=1e-5, atol=1e-5) and f(t).dtype == torch.float32
        np.testing.assert_allclose(f(t).numpy(), f(x), rtol=1e-5, atol=1e-5)


def test_captions_deterministic_and_change_with_epoch(data):
    ds = WindowDataset(data, "train", seed=3)
    texts0 = [ds[i]["text"] for i in range(len(ds))]
    for i, text in enumerate(texts0):
        assert text in BY_ID[data.episodes.loc[int(ds.win_episode[i]), "episode_id"]].captions
    assert texts0 == [WindowDataset(data, "train", seed=3)[i]["text"] for i in range(len(ds))]
    ds.set_epoch(1)
    texts1 = [ds[i]["text"] for i in range(len(ds))]
    assert texts1 != texts0
    assert len(set(texts0)) > 3  # several captions of the multi-caption clips are drawn
    ds.set_epoch(0)
    assert [ds[i]["text"] for i in range(len(ds))] == texts0


def test_dataloader_batches(data):
    spec = WindowSpec(history=6, future=3, action_chunk=2)
    loader = torch.utils.data.DataLoader(
        WindowDataset(data, "train", spec), batch_size=8, shuffle=True, num_workers=0
    )
    batches = list(loader)
    assert sum(len(b["t"]) for b in batches) == len(loader.dataset)
    b = batches[0]
    assert b["history"].shape == (8, 6, 358) and b["future"].shape == (8, 3, 358)
    assert b["actions"].shape == (8, 2, 69) and b["history_mask"].dtype == torch.bool
    assert isinstance(b["text"], list) and len(b["text"]) == 8 and b["episode"].dtype == torch.int64


def test_whole_sequences(data):
    norm = normalizer(data)
    seqs = whole_sequences(data, "train")
    train = _train(data)
    assert [s["episode_id"] for s in seqs] == [ep.episode_id for ep in train]
    for s, ep in zip(seqs, train, strict=True):
        assert s["frames"] == ep.frames and s["captions"] == ep.captions and s["states"].dtype == np.float32
        np.testing.assert_allclose(s["states"], norm.norm_state(ep.states), rtol=1e-6, atol=1e-6)
    res = whole_sequences(data, "train", n_frames=7)
    for s, ep in zip(res, train, strict=True):
        x = norm.norm_state(ep.states.astype(np.float64)).astype(np.float32)
        assert s["states"].shape == (7, 358)
        np.testing.assert_array_equal(s["states"][0], x[0])
        np.testing.assert_array_equal(s["states"][-1], x[-1])
        tq = 3 * (ep.frames - 1) / 6  # the middle sample, linear between its neighbours
        i0 = int(tq)
        mid = x[i0] + (tq - i0) * (x[min(i0 + 1, ep.frames - 1)] - x[i0])
        np.testing.assert_allclose(s["states"][3], mid, rtol=1e-5, atol=1e-5)
    single = [s for s in whole_sequences(data, "val", n_frames=4) if s["episode_id"] == "C003_1"][0]
    assert single["states"].shape == (4, 358) and np.all(single["states"] == single["states"][0])
    raw = whole_sequences(data, "test", normalize=False)
    np.testing.assert_array_equal(raw[0]["states"], BY_ID["C004_1"].states)
