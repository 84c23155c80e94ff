"""``harness generate``: captions of one's own, caption sequences, --texts files, the
judgement, the recording, the interactive session (through a pseudo-terminal), bad input."""

import json
import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from harness.cli import main
from harness.generate import read_prompts
from harness.rollout.loop import Item, rollout
from methods.mind.config import MINDConfig
from methods.mind.plugin import MIND
from tests.test_evaluator import make_dataset
from tests.test_mind import TINY


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from evaluators.contrastive import EvaluatorConfig
    from evaluators.training import train_evaluator
    from tests.test_evaluator import TINY as EV_TINY

    root = tmp_path_factory.mktemp("gen")
    data = make_dataset(root / "physgt")
    ckpt = MIND.train(data, MINDConfig(**TINY), root / "mind", progress=False)
    train_evaluator(data, root / "evaluator", EvaluatorConfig(**EV_TINY), reps=2, progress=False)
    return root, ckpt


def _exit(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return exc.value.code, capsys.readouterr().err


def test_a_caption_sequence_switches_at_a_chunk_boundary_and_is_judged(setup, tmp_path):
    root, ckpt = setup
    out = tmp_path / "g"
    argv = ["generate", "--ckpt", str(ckpt), "--evaluator", str(root / "evaluator"), "--text", "a person walks",
            "--text", "a person waves", "--at", "1", "--seconds", "2", "--reps", "2", "--out", str(out), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["judged"] and len(summary["rollouts"]) == 2
    for r in summary["rollouts"]:
        first, second = r["segments"]
        assert first["caption"] == "a person walks" and second["caption"] == "a person waves"
        # 1 s is frame 30; MIND acts every 4 frames, so the switch lands on frame 32
        assert first["end_s"] == second["start_s"] == pytest.approx(32 / 30, abs=1e-3)
        assert second["end_s"] == pytest.approx(61 / 30, abs=1e-3)
        for seg in (first, second):
            j = seg["judgement"]
            assert 1 <= j["caption_rank"] <= j["captions_ranked"] and len(j["nearest"]) == 5
            assert j["nearest_family"] in {n["family"] for n in j["nearest"]}
    # the store format: harness replay reads it; the recording holds one pose per control step
    assert main(["replay", "--rollouts", str(out), "--out", str(tmp_path / "r.rrd")]) == 0
    from rerun.chunk import RrdReader

    chunks = [c for c in RrdReader(out / "rollouts.rrd").stream().to_chunks()
              if str(c.entity_path) == "/world/env_0/bodies/Pelvis"]  # fmt: skip
    assert sum(c.num_rows for c in chunks) == 61
    captions = [c for c in RrdReader(out / "rollouts.rrd").stream().to_chunks()
                if str(c.entity_path) == "/world/env_0/caption"]  # fmt: skip
    assert sum(c.num_rows for c in captions) == 2  # the caption in force, logged where it changes


def test_texts_files_and_no_evaluator(setup, tmp_path, capsys):
    root, ckpt = setup
    plain = tmp_path / "captions.txt"
    plain.write_text("# my captions\na person jumps\n\na person bows\n")
    assert [p.text for p in read_prompts(plain, 2.0)] == ["a person jumps", "a person bows"]
    toml = tmp_path / "prompts.toml"
    toml.write_text(
        '[[prompt]]\ntext = "a person walks"\nseconds = 1.5\nsequence = [{at = 0.5, text = "a person stops"}]\n'
    )
    (p,) = read_prompts(toml, 2.0)
    assert p.seconds == 1.5 and p.switches == ((0.5, "a person stops"),)
    out = tmp_path / "t"
    assert main(["generate", "--ckpt", str(ckpt), "--texts", str(plain), "--seconds", "1", "--no-evaluator",
                 "--out", str(out), "--quiet"]) == 0  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["judged"] and [r["segments"][0]["caption"] for r in summary["rollouts"]] == [
        "a person jumps", "a person bows"]  # fmt: skip
    assert "no evaluator" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text('[[prompt]]\ntext = "x"\nspeed = 2\n')
    with pytest.raises(ValueError, match=r"bad.toml, prompt 1: unknown field\(s\) \['speed'\]"):
        read_prompts(bad, 2.0)


def test_bad_input_is_a_clear_error(setup, tmp_path, capsys):
    root, ckpt = setup
    base = ["generate", "--ckpt", str(ckpt), "--no-evaluator", "--out", str(tmp_path / "x"), "--quiet"]
    assert _exit(base + ["--text", "  "], capsys) == (
        2,
        "harness: error: the command line, caption 1: the caption is empty\n",
    )
    code, err = _exit(base + ["--text", "a", "--text", "b", "--at", "3", "--seconds", "2"], capsys)
    assert code == 2 and "--at 3 (caption 2) must be after 0 s and before the episode's end at 2 s" in err
    code, err = _exit(
        base + ["--text", "a", "--text", "b", "--text", "c", "--at", "1.5", "--at", "1"], capsys
    )
    assert code == 2 and "--at 1 (caption 3) must be after 1.5 s" in err
    code, err = _exit(base + ["--text", "a", "--at", "1"], capsys)
    assert code == 2 and "1 captions need 0 --at times" in err
    code, err = _exit(["generate", "--method", "nope", "--text", "a"], capsys)
    assert code == 2 and "unknown method 'nope'" in err
    code, err = _exit(
        ["generate", "--method", "pdp", "--ckpt", str(ckpt), "--text", "a", "--no-evaluator"], capsys
    )
    assert code == 2 and "a checkpoint of method 'mind'" in err and "not 'pdp'" in err
    with pytest.warns(UserWarning, match="the text encoder reads at most"):
        assert main(base + ["--text", " ".join(["word"] * 60), "--seconds", "0.5"]) == 0


class _HoldStill:
    """A policy that cannot change its text mid-episode: it holds the neutral pose."""

    history, chunk, checkpoint, options = 1, 2, {}, {}

    def begin(self, texts, initial_states, seed):
        from harness.sim.model import build_model
        from harness.sim.pose import neutral_qpos

        self.a = np.tile(neutral_qpos(build_model())[7:], (len(texts), self.chunk, 1))

    def act(self, state_history):
        return self.a


def test_a_method_that_cannot_change_its_text_says_so():
    with pytest.raises(ValueError, match="cannot change its text mid-episode"):
        rollout(_HoldStill(), [[Item("a", 10, switches=((4, "b"),))]], progress=False)


def _read(fd, seconds, until=None):
    buf, end = b"", time.time() + seconds
    while time.time() < end:
        ready, _, _ = select.select([fd], [], [], 0.2)
        if ready:
            try:
                buf += os.read(fd, 4096)
            except OSError:
                break
            if until and until in buf:
                break
    return buf.decode(errors="replace")


def run_interactive(extra: list[str], steps: list[tuple[bytes, str, int]], port: int) -> None:
    """`harness generate --interactive --no-viewer` through a pseudo-terminal: waits for the
    prompt, then types each line and asserts its expected text appears within its seconds;
    the session must end with exit 0."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness.cli", "generate", "--interactive", *extra, "--no-viewer", "--port", str(port)],
        stdin=slave, stdout=slave, stderr=slave, close_fds=True,
    )  # fmt: skip
    os.close(slave)
    try:
        assert "type a caption" in _read(master, 120, b"type a caption")
        for line, expect, seconds in steps:
            os.write(master, line)
            assert expect in _read(master, seconds, expect.encode())
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)


def test_interactive_session_through_a_pseudo_terminal(setup, tmp_path):
    from harness.snap import Vocabulary

    root, ckpt = setup
    out = tmp_path / "live"
    vocab = Vocabulary.from_data(root / "physgt")
    path = vocab.save(tmp_path / "vocabulary.npz")
    run_interactive(["--ckpt", str(ckpt), "--out", str(out), "--snap", "family", "--vocabulary", str(path)], [
        (b"a man is waving at his friend\n", "now: 'a man is waving at his friend'", 60),
        (b"reset\n", "reset to the neutral pose", 30),
        (b"quit\n", "saved", 60),
    ], port=9931)  # fmt: skip
    session = json.loads((out / "session.json").read_text())
    first = session["captions"][0]
    assert first["caption"] == "a man is waving at his friend" and first["latency_ms"] > 0
    # the typed line was read as a training caption of the waving family
    assert dict(zip(vocab.captions, vocab.families, strict=True))[first["read_as"]] == "fam0"
    assert session["snap"] == "family"
    assert (out / "interactive.rrd").stat().st_size > 10_000


def test_phrasings_accuracy_is_the_share_of_rollouts_nearest_their_family(setup, tmp_path):
    from studies.phrasings import measure, read_phrasings

    root, ckpt = setup
    f = tmp_path / "p.toml"
    f.write_text(
        '[families]\nwalk_forward = ["a man heads down the hall"]\nwave_one_hand = ["she hails a cab"]\n'
    )
    r = measure(f, ckpt=str(ckpt), evaluator=str(root / "evaluator"), seconds=1.0, reps=2, out=str(tmp_path / "o"),
                progress=False)  # fmt: skip
    assert r["rollouts"] == 4 and set(r["by_family"]) == {"walk_forward", "wave_one_hand"}
    assert r["nearest_family_accuracy"] == np.mean([x["nearest_family"] == x["family"] for x in r["rows"]])
    # the committed sets: five or more phrasings for every family of the library
    from harness.motion.procedural.families import FAMILIES

    sets = Path(__file__).parents[1] / "results" / "generate"
    held, val = (read_phrasings(sets / name) for name in ("heldout_phrasings.toml", "val_phrasings.toml"))
    for table in (held, val):
        assert set(table) == set(FAMILIES) and min(len(v) for v in table.values()) >= 5
    assert not {c for v in held.values() for c in v} & {c for v in val.values() for c in v}


def test_snapped_captions_are_what_the_method_reads_and_the_summary_keeps_both(setup, tmp_path):
    from harness.rollout.store import load_rollouts
    from harness.snap import Vocabulary

    root, ckpt = setup
    vocab = Vocabulary.from_data(root / "physgt")
    path = vocab.save(tmp_path / "vocabulary.npz")
    out = tmp_path / "s"
    argv = ["generate", "--ckpt", str(ckpt), "--no-evaluator", "--snap", "family", "--vocabulary", str(path),
            "--text", "a man is waving at his friend", "--text", "a kid jumping up and down", "--at", "1",
            "--seconds", "2", "--out", str(out), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["snap"] == "family" and summary["vocabulary"] == str(path)
    first, second = summary["rollouts"][0]["segments"]
    assert (
        first["caption"] == "a man is waving at his friend"
        and second["caption"] == "a kid jumping up and down"
    )
    fam = dict(zip(vocab.captions, vocab.families, strict=True))
    assert fam[first["read_as"]] == "fam0" and fam[second["read_as"]] == "fam1"  # waves, jumps
    assert 0 < first["similarity"] < 1
    # the store holds what the method read
    assert list(load_rollouts(out).table["caption"]) == [first["read_as"]]
    # off: the caption as typed, no read_as
    assert main([*argv[:4], "--snap", "off", *argv[8:]]) == 0
    seg = json.loads((out / "summary.json").read_text())["rollouts"][0]["segments"][0]
    assert seg["caption"] == "a man is waving at his friend" and "read_as" not in seg


def test_family_accuracy_of_phys_gt_itself_and_of_a_rollout_set(setup, tmp_path):
    """The judge's diagnostics: Phys-GT's own test motions replayed as rollouts are each nearest
    their own family (the motion itself is in the reference); leaving each one's clip out,
    no family of the tiny set has another test motion, so none is."""
    from evaluators.evaluator import Evaluator
    from evaluators.judge import Judge, reference_family_accuracy, rollout_family_accuracy
    from harness.data.episodes import load_dataset
    from harness.rollout.store import Rollout, load_rollouts, write_rollouts

    root, _ = setup
    ev = Evaluator.load(root / "evaluator")
    data = load_dataset(root / "physgt")
    test = data.split_episodes("test")
    rolls = []
    for k, ep in enumerate(test.itertuples()):
        rows = data.episode_rows(ep.episode_id)
        rolls.append(Rollout(caption=ep.captions[0], states=np.asarray(data.states[rows]),
                             body_pos=np.asarray(data.body_pos[rows]), qpos=np.asarray(data.qpos[rows]), item=k,
                             clip_id=ep.clip_id, family=ep.family))  # fmt: skip
    # one rollout answers another family's caption: a miss
    rolls[0] = Rollout(**{**rolls[0].__dict__, "family": rolls[1].family})
    write_rollouts(tmp_path / "r", rolls, {})
    acc = rollout_family_accuracy(Judge(ev), load_rollouts(tmp_path / "r"))
    assert acc == {"rollouts": len(test), "accuracy": pytest.approx((len(test) - 1) / len(test))}
    assert reference_family_accuracy(ev) == 0.0
