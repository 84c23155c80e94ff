"""A method from a package outside this repository, end to end: tests/plugin_example/ is copied
away from the tree, registered through the ``harness.methods`` entry-point group (a
distribution's metadata on the path, as ``pip install`` would leave it), trained with
``harness train`` on the shared workspace and rolled out with ``harness run`` in a fresh
process, with its own sampling flag in ``--help``."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.test_evaluator import make_dataset

HERE = Path(__file__).parent
ROOT = HERE.parent


def _harness(args: list[str], site: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(ROOT)]), OMP_NUM_THREADS="1")
    code = "import sys; from harness.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run(
        [sys.executable, "-c", code, *args], cwd=cwd, env=env, capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """A directory holding the package and its distribution metadata, outside the tree."""
    site = tmp_path_factory.mktemp("site")
    shutil.copytree(HERE / "plugin_example" / "harness_linear", site / "harness_linear")
    meta = site / "harness_linear-0.1.0.dist-info"
    meta.mkdir()
    (meta / "METADATA").write_text("Metadata-Version: 2.1\nName: harness-linear\nVersion: 0.1.0\n")
    (meta / "entry_points.txt").write_text("[harness.methods]\nlinear = harness_linear.plugin:Linear\n")
    return site


def test_an_outside_method_trains_and_runs_end_to_end(site, tmp_path):
    make_dataset(tmp_path / "physgt")
    helped = _harness(["run", "--method", "linear", "--help"], site, tmp_path)
    assert helped.returncode == 0, helped.stderr
    assert "--scale S" in helped.stdout and "sampling options of method linear" in helped.stdout
    trained = _harness(["train", "--method", "linear", "--data", str(tmp_path / "physgt"), "--out", str(tmp_path / "lin"), "--set", "iters=30",
                        "--quiet"], site, tmp_path)  # fmt: skip
    assert trained.returncode == 0, trained.stderr
    ran = _harness(["run", "--method", "linear", "--ckpt", str(tmp_path / "lin"), "--evaluator",
                    str(ROOT / "checkpoints" / "evaluator"), "--max-items", "32", "--reps", "1", "--batch", "32",
                    "--scale", "0.5", "--out", str(tmp_path / "run"), "--quiet"], site, tmp_path)  # fmt: skip
    assert ran.returncode == 0, ran.stderr
    # its own configs/…/cpu.toml, found through the plugin's config_dir, and the --set over it
    config = json.loads((tmp_path / "lin" / "summary.json").read_text())["config"]
    assert config["iters"] == 30 and config["batch"] == 256 and config["lr"] == 1e-2
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["method"] == "linear" and summary["sampling"] == {"scale": 0.5}
    assert summary["rollouts"] == 32 and 0.0 <= summary["fall_rate"] <= 1.0
    assert 0.0 <= summary["metrics"]["top3"]["mean"] <= 1.0
    # what it trained is what it rolled out: the checkpoint's config and the run's record
    assert summary["provenance"]["config"]["checkpoint"] == str(tmp_path / "lin")


def test_an_unregistered_method_is_refused_by_name(tmp_path):
    out = _harness(["run", "--method", "linear", "--max-items", "2"], tmp_path, tmp_path)
    assert out.returncode != 0 and "unknown method 'linear'" in out.stderr
