"""The caption paraphrase grammar (harness.motion.paraphrase) and its use by the training
windows: deterministic, meaning kept (sides, counts, speeds), something new for every
template, off = the windows as before bit for bit, every paraphrase in the token cache."""

import re
import subprocess
import sys

import numpy as np
import pytest
import torch

from harness.data.episodes import Episode, finalize, load_dataset, write_episode
from harness.data.windows import CaptionDraw, WindowDataset, _mix
from harness.motion.captions import _WORD as SIDE_WORD
from harness.motion.captions import mirror_caption
from harness.motion.paraphrase import FAMILY_RULES, GERUND, Rule, grammar_size, paraphrase, paraphrases
from harness.motion.procedural.families import FAMILIES
from methods.common.text import TokenCache

N = 8  # paraphrases per caption, as MINDConfig.paraphrases_per_caption

# a word class of the meaning a paraphrase must keep, counted independently of the grammar's rules
SLOW = re.compile(r"\b(slow|slowly|leisurely|unhurriedly|unhurried|hurrying)\b")
FAST = re.compile(r"\b(quickly|rapidly|swiftly|briskly|brisk|fast|speedily|hurry)\b")
NORMAL = re.compile(r"\b(normal|ordinary|regular|steadily|steady)\b")
NUMBER = {"once": 1, "twice": 2, "single": 1, "one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6,
          "seven": 7, "eight": 8, "nine": 9, "ten": 10}  # fmt: skip
LIMB = {"hand", "hands", "arm", "arms", "foot", "feet", "leg", "legs", "knee", "knees", "palm", "palms"}


def sides(text: str) -> list[str]:
    return [w.lower().replace("anti", "counter").replace("-", "") for w in SIDE_WORD.findall(text)]


def counts(text: str) -> list[int]:
    """The repetition counts a caption states (a number before a limb says which limbs, not how
    often: "two hands" and "both hands" are the same)."""
    words = re.findall(r"[a-z0-9]+", text.lower())
    out = []
    for w, nxt in zip(words, [*words[1:], ""], strict=True):
        if nxt in LIMB:
            continue
        if w in NUMBER:
            out.append(NUMBER[w])
        elif w.isdigit():
            out.append(int(w))
    return sorted(out)


def speeds(text: str) -> tuple[int, int, int]:
    t = text.lower()
    return len(SLOW.findall(t)), len(NORMAL.findall(t)), len(FAST.findall(t))


def library_captions() -> list[tuple[str, str]]:
    """(family, caption): every template of every family at every parameter combination, as
    the library writes them (subjects, tempo words, capitals)."""
    out = []
    for name, fam in FAMILIES.items():
        for ci, p in enumerate(fam.combinations()):
            out += [(name, c) for c in fam.captions(p, np.random.default_rng(ci), k=len(fam.templates(p)))]
    return out


@pytest.fixture(scope="module")
def captions():
    return library_captions()


def test_every_family_has_a_grammar_and_every_template_verb_an_ing_form(captions):
    assert set(FAMILY_RULES) == set(FAMILIES)
    size = grammar_size()
    assert size["forms"] == 5 and size["phrases"] > 300
    subject = re.compile(r"(?:^|, )(?:the person|a person|someone|somebody|a human|a woman|a man) (?:gently |side )?([a-z]+)",
                         re.I)  # fmt: skip
    verbs = {m.group(1) for _, c in captions for m in [subject.search(c)] if m}
    assert verbs and verbs <= set(GERUND), sorted(verbs - set(GERUND))


def test_paraphrases_keep_sides_counts_and_speeds_and_change_every_template(captions):
    for family, c in captions:
        for j, p in enumerate(paraphrases(c, family, N)):
            where = f"{family}: {c!r} -> {p!r} (index {j})"
            assert p.lower() != c.lower(), where
            assert sides(p) == sides(c), where
            assert counts(p) == counts(c), where
            assert speeds(p) == speeds(c), where
            assert "{" not in p and "\x00" not in p, where


def test_every_family_gets_words_its_templates_do_not_have(captions):
    for name in FAMILIES:
        own = {w for f, c in captions if f == name for w in re.findall(r"[a-z]+", c.lower())}
        said = {
            w
            for f, c in captions
            if f == name
            for p in paraphrases(c, f, N)
            for w in re.findall(r"[a-z]+", p.lower())
        }
        assert len(said - own) >= 5, f"{name}: only {sorted(said - own)} new"


def test_deterministic_in_every_process_and_mirror_commutes(captions):
    some = captions[::97]
    first = [paraphrase(c, f, 3) for f, c in some]
    assert first == [paraphrase(c, f, 3) for f, c in some]
    assert len({paraphrase(some[0][1], some[0][0], j) for j in range(N)}) >= 4  # the indices differ
    code = "import sys, json; from harness.motion.paraphrase import paraphrase; " \
           "print(json.dumps([paraphrase(c, f, 3) for f, c in json.load(sys.stdin)]))"  # fmt: skip
    import json

    out = subprocess.run([sys.executable, "-c", code], input=json.dumps(some), capture_output=True, text=True,
                         check=True).stdout  # fmt: skip
    assert json.loads(out) == first
    # a caption's mirror is paraphrased into its paraphrase's mirror: no rule looks at the side
    for f, c in captions[::11]:
        for j in range(3):
            assert paraphrase(mirror_caption(c), f, j) == mirror_caption(paraphrase(c, f, j))


def test_words_outside_the_templates_and_bad_input():
    # a caption of no library family (HumanML3D's) gets the shared words only; its subject stays
    assert paraphrase("the man jumps twice", "", 0).lower().endswith(("twice", "two times"))
    with pytest.raises(ValueError, match="empty"):
        paraphrase("  ", "walk_forward")
    with pytest.raises(ValueError, match="paraphrase.py: rule .* writes a side word"):
        Rule(r"\bturns\b", ("turns", "turns left"))


def _episode(k: int, family: str, split: str = "train") -> Episode:
    rng = np.random.default_rng(k)
    fam = FAMILIES[family]
    combos = fam.combinations()
    caps = fam.captions(combos[k % len(combos)], rng, k=3)
    frames = int(rng.integers(12, 25))
    return Episode(
        episode_id=f"E{k:02d}", clip_id=f"P{k:05d}", split=split, family=family, captions=caps, noisy=False,
        noise_std=0.0, success=True, gmpjpe_mm=10.0, max_error_mm=20.0, seconds=frames / 30,
        states=rng.normal(size=(frames, 358)).astype(np.float32),
        actions=rng.normal(size=(frames, 69)).astype(np.float32),
        body_pos=rng.normal(size=(frames, 24, 3)).astype(np.float32), lowest=np.zeros(frames, np.float32),
        qpos=rng.normal(size=(frames, 76)).astype(np.float32),
    )  # fmt: skip


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("paraphrase_data") / "physgt"
    families = ["walk_forward", "wave_one_hand", "squat", "kick", "hop_one_foot", "clap"]
    order = []
    for k in range(12):
        ep = _episode(k, families[k % len(families)])
        write_episode(root, ep)
        order.append(ep.episode_id)
    finalize(root, order, {"synthetic": True})
    return load_dataset(root)


def _same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], torch.Tensor):
            assert torch.equal(a[k], b[k]), k
        else:
            assert a[k] == b[k], k


def test_off_draws_the_windows_of_before_bit_for_bit(data):
    plain = WindowDataset(data, "train", seed=5)
    off = WindowDataset(
        data, "train", seed=5, captions=CaptionDraw(paraphrase=0.0, paraphrases=3), segments={}
    )
    for epoch in (0, 2):
        plain.set_epoch(epoch)
        off.set_epoch(epoch)
        for i in range(0, len(plain), 7):
            _same(plain[i], off[i])
            # the rule of the caption draw from before the option existed
            caps = plain._captions[plain._k[i]]
            assert plain[i]["text"] == caps[_mix(5, epoch, i) % len(caps)]


def test_on_paraphrases_about_p_of_the_windows_and_nothing_else_changes(data):
    plain = WindowDataset(data, "train", seed=1)
    on = WindowDataset(data, "train", seed=1, captions=CaptionDraw(paraphrase=0.5, paraphrases=N))
    fam = {k: f for k, f in enumerate(on._family)}
    swapped = 0
    for i in range(len(on)):
        a, b = plain[i], on[i]
        for key in ("history", "future", "actions", "history_mask", "future_mask", "action_mask"):
            assert torch.equal(a[key], b[key])
        if a["text"] != b["text"]:
            swapped += 1
            assert b["text"] in paraphrases(a["text"], fam[on._k[i]], N)
    assert 0.35 < swapped / len(on) < 0.65
    first = [on[i]["text"] for i in range(40)]
    assert first == [WindowDataset(data, "train", seed=1, captions=on.draw)[i]["text"] for i in range(40)]
    on.set_epoch(1)  # another epoch, other draws
    assert [on[i]["text"] for i in range(40)] != first


class _Backbone:
    """A stand-in for the frozen text encoder: what the cache asked of it, features of zeros."""

    width = 4

    def __init__(self):
        self.asked: list[str] = []

    def token_table(self, captions):
        self.asked += list(captions)
        return np.zeros((len(captions), 3, self.width), np.float16), np.ones((len(captions), 3), bool)


def test_the_token_cache_holds_every_paraphrase_before_training(data):
    ds = WindowDataset(data, "train", seed=2, captions=CaptionDraw(paraphrase=0.7, paraphrases=N))
    backbone = _Backbone()
    cache = TokenCache(backbone)
    texts = ds.texts()
    cache.add(texts)
    originals = {c for caps in ds._captions for c in caps}
    assert originals <= set(texts) and len(texts) <= len(originals) * (1 + N)
    asked = len(backbone.asked)
    for epoch in range(4):
        ds.set_epoch(epoch)
        drawn = [ds[i]["text"] for i in range(len(ds))]
        cache.batch(drawn)
        assert set(drawn) <= set(texts)
    assert len(backbone.asked) == asked  # nothing encoded after the start: a bounded, fixed cache
