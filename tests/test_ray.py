"""Collections and sweeps on Ray (a local instance that starts and stops itself): the same
data hash and the same summaries as the local executor."""

import json
import time

import pytest

from harness.cli import main

ray = pytest.importorskip("ray")


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    from harness.motion.library import LibraryConfig, build_procedural_library

    root = tmp_path_factory.mktemp("ray")
    build_procedural_library(
        root / "motions", LibraryConfig(clips=29, seed=5, mirror=False), workers=1, progress=False
    )
    return root


def test_collect_on_ray_gives_the_local_data_hash(library):
    base = ["collect", "--motions", str(library / "motions"), "--clips", "4", "--noisy", "1", "--no-retries",
            "--workers", "2", "--quiet"]  # fmt: skip
    assert main([*base, "--out", str(library / "local")]) == 0
    t0 = time.perf_counter()
    assert main([*base, "--out", str(library / "ray"), "--executor", "ray"]) == 0
    assert time.perf_counter() - t0 < 300  # the Ray instance starts and stops within bounded time
    assert not ray.is_initialized()
    local = json.loads((library / "local" / "summary.json").read_text())
    remote = json.loads((library / "ray" / "summary.json").read_text())
    assert local["data_hash"] == remote["data_hash"] and local["episodes"] == remote["episodes"] == 8


def test_sweep_on_ray_gives_the_local_summaries(tmp_path):
    from evaluators.contrastive import EvaluatorConfig
    from evaluators.training import train_evaluator
    from tests.test_evaluator import TINY as EV_TINY
    from tests.test_evaluator import make_dataset

    make_dataset(tmp_path / "physgt")
    train_evaluator(make_dataset(tmp_path / "ev_data"), tmp_path / "evaluator", EvaluatorConfig(**EV_TINY), reps=2,
                    progress=False)  # fmt: skip
    out = {}
    for executor in ("local", "ray"):
        assert main(["sweep", "configs/sweeps/mind_ablation.toml", "--profile", "smoke", "--only", "R2",
                     "--data", str(tmp_path / "physgt"), "--evaluator", str(tmp_path / "evaluator"),
                     "--cache", str(tmp_path / f"cache_{executor}"), "--out", str(tmp_path / f"tables_{executor}"),
                     "--executor", executor, "--quiet"]) == 0  # fmt: skip
        s = json.loads(
            (tmp_path / f"tables_{executor}" / "smoke" / "mind_ablation" / "R2_seed0.json").read_text()
        )
        out[executor] = (s["metrics"], s["physics"], s["fall_rate"])
    assert out["local"] == out["ray"]
