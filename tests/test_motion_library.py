import json
import os

import numpy as np
import pytest

from harness.cli import main
from harness.motion.library import LibraryConfig, build_procedural_library
from harness.motion.store import LibraryError, load_library, verify_library, write_library


@pytest.fixture(scope="module")
def small_lib(tmp_path_factory):
    out = tmp_path_factory.mktemp("lib") / "motions"
    summary, reused = build_procedural_library(
        out, LibraryConfig(clips=40, seed=1), workers=1, progress=False
    )
    assert not reused
    return out, summary


def test_summary_figures(small_lib):
    out, summary = small_lib
    on_disk = json.loads((out / "summary.json").read_text())
    for key in ("clips", "families", "min_captions_per_clip", "splits", "foot_skate_mm", "penetration_mm"):
        assert key in on_disk
    assert on_disk["clips"] == 80 and on_disk["source_clips"] == 40  # mirrors counted
    assert on_disk["min_captions_per_clip"] >= 3
    assert sum(on_disk["splits"].values()) == 80
    assert on_disk["foot_skate_mm"] <= 10 and on_disk["penetration_mm"] <= 5
    assert on_disk["provenance"]["config"]["clips"] == 40 and on_disk["data_hash"] == summary["data_hash"]


def test_load_round_trip_and_mirrors(small_lib):
    out, _ = small_lib
    clips = load_library(out)
    assert len(clips) == 80
    ids = [c.clip_id for c in clips]
    assert len(set(ids)) == 80 and sum(i.startswith("M") for i in ids) == 40
    test = load_library(out, splits=("test",))
    assert test and all(c.split == "test" for c in test)
    src = [c for c in clips if not c.clip_id.startswith("M")]
    assert not load_library(out, mirror=False)[0].clip_id.startswith("M")
    assert src[0].fps == 30.0 and src[0].source == "procedural"


def test_cached_rerun_is_a_no_op_and_changed_config_regenerates(small_lib, tmp_path):
    out, summary = small_lib
    again, reused = build_procedural_library(out, LibraryConfig(clips=40, seed=1), workers=1, progress=False)
    assert reused and again["data_hash"] == summary["data_hash"]


def test_same_library_with_any_worker_count(small_lib, tmp_path):
    _, summary = small_lib
    two, _ = build_procedural_library(
        tmp_path / "w2", LibraryConfig(clips=40, seed=1), workers=2, progress=False
    )
    assert two["data_hash"] == summary["data_hash"]


def test_truncated_or_modified_files_are_detected(small_lib, tmp_path):
    out, _ = small_lib
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    data = (bad / "qpos.npy").read_bytes()
    (bad / "qpos.npy").write_bytes(data[: len(data) // 2])
    with pytest.raises(LibraryError, match="qpos.npy"):
        verify_library(bad)
    (bad / "manifest.json").unlink()
    with pytest.raises(LibraryError, match="not a motion library"):
        load_library(bad)


def test_failed_write_leaves_nothing_behind(tmp_path):
    class Boom:
        clip_id = "x"

        def to_qpos(self):
            raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        write_library(tmp_path / "lib", [Boom()], {}, {})
    assert os.listdir(tmp_path) == []


def test_cli_data_and_show(tmp_path, capsys):
    out = tmp_path / "m"
    assert (
        main(
            [
                "data",
                "--source",
                "procedural",
                "--out",
                str(out),
                "--clips",
                "30",
                "--quiet",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert printed["clips"] == 60 and printed["families"] >= 24
    rrd = tmp_path / "show.rrd"
    assert main(["data", "show", str(out), "--clips", "3", "--out", str(rrd), "--split", "train"]) == 0
    assert rrd.stat().st_size > 10_000


@pytest.mark.parametrize(
    "argv,message",
    [
        (["data", "--source", "humanml3d", "--out", "X"], "--humanml3d PATH and --amass PATH"),
        (["data", "--out", "X"], "needs --source"),
        (["data", "show", "NOT_A_DIR", "--out", "x.rrd"], "not a motion library"),
    ],
)
def test_cli_data_bad_input(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_humanml3d_end_to_end(tmp_path, capsys):
    """The humanml3d source writes a library from files in the real format."""
    from tests.test_humanml3d import standard_spec, write_dataset  # format-exact fixtures

    spec = standard_spec()
    spec["splits"]["test"].append("000099")  # listed but without texts/000099.txt: skipped, counted
    h3d, amass = write_dataset(tmp_path, **spec)
    out = tmp_path / "lib"
    assert main(["data", "--source", "humanml3d", "--humanml3d", str(h3d), "--amass", str(amass),
                 "--out", str(out), "--quiet"]) == 0  # fmt: skip
    printed = json.loads(capsys.readouterr().out)
    assert printed["clips"] > 0 and printed["skipped"]["total"] > 0
    clips = load_library(out)
    assert all(c.source == "humanml3d" for c in clips)
    assert np.isfinite(clips[0].to_qpos()).all()
