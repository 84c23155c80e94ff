"""Caption snapping (harness.snap): the vocabulary of a collection's train split, its file,
and a caption of one's own read as the nearest training caption or family."""

import numpy as np
import pytest

from harness.snap import Snapper, Vocabulary, make_snapper
from tests.test_evaluator import VERBS, make_dataset


@pytest.fixture(scope="module")
def vocab(tmp_path_factory):
    root = tmp_path_factory.mktemp("snap")
    data = make_dataset(root / "physgt")
    v = Vocabulary.from_data(root / "physgt")
    path = v.save(root / "vocabulary.npz", {"command": "test"})
    return data, v, path


def test_the_vocabulary_is_the_train_splits_captions_and_survives_its_file(vocab):
    data, v, path = vocab
    train = data.split_episodes("train")
    assert set(v.captions) == {c for caps in train["captions"] for c in caps}
    assert len(v.captions) == 2 * len(VERBS) and v.data_hash == data.data_hash
    assert dict(zip(v.captions, v.families, strict=True))["a person waves"] == "fam0"
    back = Vocabulary.load(path)
    assert back.captions == v.captions and back.families == v.families and back.data_hash == v.data_hash
    # float16 on disk, unit norm again after loading
    assert np.allclose(back.embeddings, v.embeddings, atol=2e-3)
    assert np.allclose(np.linalg.norm(back.embeddings, axis=1), 1.0, atol=1e-5)
    assert back.meta["provenance"] == {"command": "test"}


def test_a_caption_of_ones_own_is_read_as_the_nearest_training_caption_or_family(vocab):
    _, v, _ = vocab
    typed = ["a person waves", "a man is waving at his friend", "a kid jumping up and down"]
    for mode in ("caption", "family"):
        out = Snapper(v, mode)(typed)
        assert [s.typed for s in out] == typed
        assert all(s.text in v.captions for s in out)
        assert out[0].text == "a person waves" and out[0].similarity == pytest.approx(1.0, abs=2e-3)
        assert [s.family for s in out] == ["fam0", "fam0", "fam1"]
        assert out[1].similarity < 1.0
    off = Snapper(None, "off")(typed)
    assert [s.text for s in off] == typed and all(s.similarity == 1.0 for s in off)


def test_bad_modes_files_and_unlabelled_vocabularies_are_clear_errors(vocab, tmp_path, monkeypatch):
    _, v, _ = vocab
    with pytest.raises(ValueError, match="--snap 'nearest': expected one of off, caption, family"):
        Snapper(v, "nearest")
    with pytest.raises(ValueError, match="--snap caption needs a caption vocabulary"):
        Snapper(None, "caption")
    bad = tmp_path / "v.npz"
    bad.write_bytes(b"not an npz")
    with pytest.raises(ValueError, match="v.npz: not a caption vocabulary"):
        Vocabulary.load(bad)
    unlabelled = Vocabulary(v.captions, ("",) * len(v.captions), v.embeddings, v.backbone, v.data_hash, {})
    with pytest.raises(ValueError, match="have no families"):
        Snapper(unlabelled, "family")
    assert Snapper(unlabelled, "caption")(["a person waves"])[0].family is None
    with pytest.raises(ValueError, match="none.npz: not a caption vocabulary"):
        make_snapper("family", str(tmp_path / "none.npz"))
    monkeypatch.chdir(tmp_path)  # no runs/vocabulary.npz here
    with pytest.raises(ValueError, match="no caption vocabulary .* `harness vocabulary --data runs/physgt`"):
        make_snapper("family", None)


def test_a_vocabulary_of_other_data_than_the_checkpoint_warns(vocab):
    _, _, path = vocab
    with pytest.warns(UserWarning, match="the vocabulary comes from data"):
        snapper, where = make_snapper("caption", str(path), data_hash="0123456789abcdef")
    assert where == str(path) and snapper.mode == "caption"
    snapper, where = make_snapper("off", str(path))
    assert where is None and snapper.mode == "off"
