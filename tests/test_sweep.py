"""``harness sweep`` and ``harness tables`` on the smoke profile: every cell of the ablation,
latent and comparison sweeps trained and rolled out (a cell shared by two sweeps trained
once, a second call all cached), then every table and the latent figure from the summaries."""

import json
import os
import shutil
from datetime import datetime

import pytest

from harness.cli import main
from harness.pipeline.sweep import plan
from harness.pipeline.sweep_file import read_sweep
from tests.test_evaluator import make_dataset

SWEEPS = "configs/sweeps"


@pytest.fixture(scope="module")
def ready(tmp_path_factory):
    from evaluators.contrastive import EvaluatorConfig
    from evaluators.training import train_evaluator
    from tests.test_evaluator import TINY as EV_TINY

    root = tmp_path_factory.mktemp("sweep")
    make_dataset(root / "physgt")
    train_evaluator(make_dataset(root / "physgt_ev"), root / "evaluator", EvaluatorConfig(**EV_TINY), reps=2,
                    progress=False)  # fmt: skip
    return root


def _args(root, *extra):
    return ["--profile", "smoke", "--data", str(root / "physgt"), "--evaluator", str(root / "evaluator"),
            "--cache", str(root / "cache"), "--out", str(root / "tables"), "--quiet", "--jobs", "2", *extra]  # fmt: skip


def test_every_cell_config_is_validated_before_anything_runs(ready, tmp_path):
    bad = tmp_path / "bad.toml"
    text = (
        open(f"{SWEEPS}/mind_ablation.toml")
        .read()
        .replace("set = { use_hip = false }", "set = { use_hip = 3 }")
    )
    bad.write_text(text)
    with pytest.raises(ValueError, match="cell R4: .*use_hip expects bool"):
        plan(read_sweep(bad), "smoke", ready / "physgt", ready / "evaluator", tmp_path / "cache")
    assert not (tmp_path / "cache").exists()


def test_smoke_sweeps_then_tables(ready, capsys):
    root = ready
    # the comparison with one more row whose method is not registered: its note is printed
    comparison = root / "comparison.toml"
    comparison.write_text(open(f"{SWEEPS}/comparison.toml").read().replace(
        "[profiles.smoke]",
        '[[cells]]\nname = "kimodo"\nlabel = "Kimodo++"\nmethod = "kimodo"\nnote = "not built yet"\n\n[profiles.smoke]',
    ))  # fmt: skip
    for name in ("mind_ablation", "mind_latent", "mind_scale"):
        assert main(["sweep", f"{SWEEPS}/{name}.toml", *_args(root)]) == 0
    # CLoSD's planner learns the clips the expert tracked, which this synthetic Phys-GT has not
    # (tests/test_closd.py trains it on a real collection): its two rows print their reason
    assert main(["sweep", str(comparison), *_args(root), "--only", "physgt,pdp,uniphys,mind,kimodo"]) == 0
    trained = list((root / "cache" / "train").iterdir())
    # 6 ablation rows + 4 latent points (L32_D4 is R6) + 3 compute points (x1 is R6) + PDP +
    # UniPhys + MIND (R6 again): 15 trainings
    assert len(trained) == 15
    scaled = json.loads((root / "tables" / "smoke" / "mind_scale" / "x3_seed0.json").read_text())
    assert scaled["split"] == "val" and 0 < scaled["physgt_val"]["top3"] <= 1
    assert (root / "tables" / "smoke" / "comparison" / "uniphys_seed0.json").exists()
    capsys.readouterr()
    assert main(["sweep", f"{SWEEPS}/mind_ablation.toml", *_args(root)]) == 0
    out = capsys.readouterr().out
    assert out.count(": cached") == 13 and ": to do" not in out  # Phys-GT's row + 6 x (train, run)
    files = [f"{SWEEPS}/{n}.toml" for n in ("mind_ablation", "mind_latent", "mind_scale")] + [str(comparison)]
    assert main(["tables", *files, "--profile", "smoke", "--cells", str(root / "tables")]) == 0
    made = root / "tables" / "smoke"
    for layout in ("ablation", "physics_ablation", "comparison", "physics_comparison"):
        for fmt in ("md", "tex", "csv"):
            assert (made / f"{layout}.{fmt}").stat().st_size > 0
    assert (made / "mind_latent.png").stat().st_size > 1000 and (made / "mind_latent.csv").exists()
    import pandas as pd

    curve = pd.read_csv(made / "mind_scale.csv").set_index("cell")
    assert (made / "mind_scale.png").stat().st_size > 1000
    assert list(curve["iters"]) == [4, 12, 40, 40] and list(curve["width"]) == [16, 16, 16, 256]
    assert curve["top3_ratio"].notna().all() and curve["fall_rate"].between(0, 1).all()
    comparison = (made / "comparison.md").read_text()
    assert "— (not built yet)" in comparison and "Top-3 / Phys-GT" in comparison and "**" in comparison
    assert "The paper's numbers" in comparison and "0.7299±0.0042" in comparison
    ablation = (made / "ablation.md").read_text()
    for r in ("R1", "R2", "R3", "R4", "R5", "R6"):
        assert f"| {r}:" in ablation
    # every row's top-3 as a fraction of the Phys-GT row's (the fifth column)
    rows = {
        line.split(" | ")[0]: line.split(" | ")
        for line in ablation.splitlines()
        if line.startswith("| R") and ":" in line.split(" | ")[0]
    }
    assert all(float(cols[4].strip("*<u/>")) > 0 for cols in rows.values()), rows
    assert "state_adaln" in ablation  # the footer names the fields every row keeps


def test_plan_track_rolls_out_the_closd_planner_trained_once(ready, tmp_path):
    jobs = plan(read_sweep(f"{SWEEPS}/comparison.toml"), "smoke", ready / "physgt", ready / "evaluator",
                tmp_path / "cache", only=["closd", "plan_track"])  # fmt: skip
    trains = [j for j in jobs if j.kind == "train"]
    runs = {j.cell.name: j for j in jobs if j.kind == "run"}
    assert len(trains) == 1 and trains[0].argv[:3] == ("train", "--method", "closd")
    assert runs["plan_track"].argv[:3] == ("run", "--method", "plan_track")
    assert runs["plan_track"].argv[4] == runs["closd"].argv[4] == str(trains[0].out / "model.pt")
    assert runs["plan_track"].key != runs["closd"].key


def test_jobs_run_as_chains_a_training_then_the_runs_of_its_checkpoint(ready, tmp_path):
    from harness.pipeline.sweep import _chains

    jobs = plan(read_sweep("comparison"), "smoke", ready / "physgt", ready / "evaluator", tmp_path / "cache")
    chains = _chains(jobs)
    assert sorted(id(j) for c in chains for j in c) == sorted(id(j) for j in jobs)  # each job once
    assert [j.kind for j in chains[0]] == ["physgt"]
    for chain in chains[1:]:
        if chain[0].kind == "run" and "--ckpt" not in chain[0].argv:  # a reference row (stand): no training
            assert len(chain) == 1
            continue
        assert chain[0].kind == "train" and [j.kind for j in chain[1:]] == ["run"] * (len(chain) - 1)
        assert all(j.argv[4] == str(chain[0].out / "model.pt") for j in chain[1:])
    closd = next(c for c in chains if c[0].argv[:3] == ("train", "--method", "closd"))
    assert [j.cell.name for j in closd[1:]] == ["closd", "plan_track"]  # one planner, both rows after it
    # a run whose training is cached runs alone
    runs = [j for j in jobs if j.kind == "run"]
    assert _chains(runs) == [[j] for j in runs]


def test_a_row_of_another_evaluator_is_refused(ready, tmp_path):
    cells = tmp_path / "tables"
    # its own cells (from the shared cache: cached after the smoke sweeps, trained when run alone)
    args = _args(ready)
    args[args.index("--out") + 1] = str(cells)
    assert main(["sweep", f"{SWEEPS}/comparison.toml", *args, "--only", "physgt,pdp,mind"]) == 0
    victim = cells / "smoke" / "comparison" / "pdp_seed0.json"
    summary = json.loads(victim.read_text())
    summary["sweep"]["evaluator_hash"] = "somewhere-else"
    victim.write_text(json.dumps(summary))
    assert main(["tables", f"{SWEEPS}/comparison.toml", "--profile", "smoke", "--cells", str(cells)]) == 0
    assert "refused: data / evaluator hash" in (cells / "smoke" / "comparison.md").read_text()


def test_reuse_adopts_the_pipeline_stages_that_are_exactly_a_cells_jobs(ready, tmp_path, capsys):
    from harness.pipeline import reproduce as rp

    runs = tmp_path / "runs"  # a reproduce output: its data and evaluator given, MIND's two stages run
    shutil.copytree(ready / "physgt", runs / "physgt")
    shutil.copytree(ready / "evaluator", runs / "evaluator")
    stages = {s.name: s for s in rp.STAGES}
    given = {n: {"key": "given", "output_hash": stages[n].output_hash(runs), "inputs": {}, "command": "given"}
             for n in ("physgt", "evaluator")}  # fmt: skip
    (runs / rp.RECORD).write_text(json.dumps({"profile": "smoke", "stages": given}))
    rp.reproduce(runs, workers=1, start="mind", until="run_mind", progress=False, profile="smoke")
    args = ["--profile", "smoke", "--data", str(runs / "physgt"), "--evaluator", str(runs / "evaluator"),
            "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "tables"), "--quiet", "--reuse", str(runs)]  # fmt: skip
    capsys.readouterr()
    assert main(["sweep", "mind_ablation", *args, "--dry-run"]) == 0
    out = capsys.readouterr().out
    # R6 is the pipeline's MIND; R5 (no IIP) is another config, and seed 1 another training
    assert f"R6 seed 0 train: adopt {runs / 'mind' / 'cpu'}" in out
    assert f"R6 seed 0 run: adopt {runs / 'run' / 'mind'}" in out
    assert "R5 seed 0 train: to do" in out and "R5 seed 0 run: to do" in out
    assert main(["sweep", "mind_ablation", *args, "--dry-run", "--only", "R6", "--seeds", "1"]) == 0
    assert "R6 seed 1 train: to do" in capsys.readouterr().out
    assert not (tmp_path / "cache").exists()  # a dry run adopts nothing
    # the project's comparison samples MIND at its val choice, which the pipeline's plain run_mind
    # is not (so its tables stage runs that row again); here the cell as the pipeline runs it
    lines = open(f"{SWEEPS}/comparison.toml").read().splitlines(keepends=True)
    comparison = tmp_path / "comparison.toml"
    comparison.write_text("".join(line for line in lines if not line.startswith("sampling = ")))
    assert main(["sweep", str(comparison), *args, "--only", "physgt,mind", "--tables"]) == 0
    made = tmp_path / "tables" / "smoke"
    cell = json.loads((made / "comparison" / "mind_seed0.json").read_text())
    source = json.loads((runs / "run" / "mind" / "summary.json").read_text())
    assert cell["metrics"] == source["metrics"] and cell["sweep"]["adopted_from"] == str(
        runs / "run" / "mind"
    )
    call = json.loads((made / "comparison.json").read_text())
    assert call["ran"] == 1 and len(call["adopted"]) == 2  # only the Phys-GT row's physics ran
    assert "| MIND |" in (made / "comparison.md").read_text()
    # adopted entries are cache entries like any other: a second call runs nothing
    capsys.readouterr()
    assert main(["sweep", str(comparison), *args, "--only", "physgt,mind"]) == 0
    assert capsys.readouterr().out.count(": cached") == 3


def test_reuse_adopts_a_finished_plain_training_of_a_cells_config(ready, tmp_path, capsys):
    """A training made by `harness train --out DIR` with a cell's resolved config (the budget
    trainings) is adopted for that cell's training job; its run is then run as usual."""
    jobs = plan(read_sweep("comparison"), "smoke", ready / "physgt", ready / "evaluator", tmp_path / "cache",
                only=["pdp"])  # fmt: skip
    argv = list(next(j for j in jobs if j.kind == "train").argv)
    plain = tmp_path / "plain_pdp"
    argv[argv.index("--out") + 1] = str(plain)
    assert main([*argv, "--quiet"]) == 0
    other = tmp_path / "plain_pdp_seed1"  # the same config but another seed: another job
    seeded = [*argv, "--set", "seed=1", "--quiet"]
    seeded[seeded.index("--out") + 1] = str(other)
    assert main(seeded) == 0
    args = ["--profile", "smoke", "--data", str(ready / "physgt"), "--evaluator", str(ready / "evaluator"),
            "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "tables"), "--quiet", "--only", "pdp"]  # fmt: skip
    capsys.readouterr()
    assert (
        main(["sweep", "comparison", *args, "--reuse", str(other), "--reuse", str(plain), "--dry-run"]) == 0
    )
    out = capsys.readouterr().out
    assert f"pdp seed 0 train: adopt {plain}" in out and "pdp seed 0 run: to do" in out
    assert main(["sweep", "comparison", *args, "--reuse", str(plain)]) == 0
    entry = next(j for j in jobs if j.kind == "train").out
    assert json.loads((entry / "sweep_key.json").read_text())["adopted_from"] == str(plain)
    assert (entry / "model.pt").read_bytes() == (plain / "model.pt").read_bytes()
    assert (
        json.loads((tmp_path / "tables" / "smoke" / "comparison" / "pdp_seed0.json").read_text())["rollouts"]
        > 0
    )
    unfinished = tmp_path / "unfinished"
    shutil.copytree(plain, unfinished)
    (unfinished / "last.pt").write_bytes(b"")
    with pytest.raises(SystemExit):
        main(["sweep", "comparison", *args, "--reuse", str(unfinished), "--dry-run"])
    assert "an unfinished training" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sweep", "comparison", *args, "--reuse", str(tmp_path / "nothing"), "--dry-run"])
    assert "nor a finished `harness train --out` one" in capsys.readouterr().err


def test_reuse_adopts_a_finished_plain_run_of_the_job_it_would_make(ready, tmp_path, capsys):
    """A rollout made by `harness run --out DIR` (the budget rows' test runs) is adopted for the
    run job that would make it: the same options and protocol, the same checkpoint by content
    and the sweep's evaluator; one at another seed, of another checkpoint or made with another
    evaluator file is not."""
    jobs = plan(read_sweep("comparison"), "smoke", ready / "physgt", ready / "evaluator", tmp_path / "cache",
                only=["pdp"])  # fmt: skip
    train = next(j for j in jobs if j.kind == "train")
    run = next(j for j in jobs if j.kind == "run")
    plain, other = tmp_path / "plain_pdp", tmp_path / "plain_pdp_seed1"
    for out, extra in ((plain, []), (other, ["--set", "seed=1"])):
        argv = [*train.argv, *extra, "--quiet"]
        argv[argv.index("--out") + 1] = str(out)
        assert main(argv) == 0

    def rolled(out, ckpt, *extra):
        argv = [*run.argv, *extra, "--quiet"]
        argv[argv.index("--ckpt") + 1] = str(ckpt / "model.pt")
        argv[argv.index("--out") + 1] = str(out)
        assert main(argv) == 0
        return out

    same = rolled(tmp_path / "run_same", plain)
    assert json.loads((same / "summary.json").read_text())["inputs"]["checkpoint"]
    seeded = rolled(tmp_path / "run_seed3", plain, "--seed", "3")
    of_other = rolled(tmp_path / "run_other", other)
    args = ["--profile", "smoke", "--data", str(ready / "physgt"), "--evaluator", str(ready / "evaluator"),
            "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "tables"), "--quiet", "--only", "pdp"]  # fmt: skip
    capsys.readouterr()
    reuse = ["--reuse", str(plain), "--reuse", str(seeded), "--reuse", str(of_other)]
    assert main(["sweep", "comparison", *args, *reuse, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert f"pdp seed 0 train: adopt {plain}" in out and "pdp seed 0 run: to do" in out
    assert main(["sweep", "comparison", *args, *reuse, "--reuse", str(same), "--dry-run"]) == 0
    assert f"pdp seed 0 run: adopt {same}" in capsys.readouterr().out
    # the same run judged by an evaluator file that differs from the sweep's: not adopted
    summary = json.loads((same / "summary.json").read_text())
    moved = tmp_path / "run_other_evaluator"
    shutil.copytree(same, moved)
    (moved / "summary.json").write_text(
        json.dumps({**summary, "inputs": {**summary["inputs"], "evaluator": "0" * 16}})
    )
    assert (
        main(["sweep", "comparison", *args, "--reuse", str(plain), "--reuse", str(moved), "--dry-run"]) == 0
    )
    assert "pdp seed 0 run: to do" in capsys.readouterr().out
    # a run recorded before runs kept their inputs' hashes: matched by the files at its paths,
    # only while they are unchanged since it began
    old = tmp_path / "run_before_inputs"
    shutil.copytree(same, old)
    (old / "summary.json").write_text(json.dumps({k: v for k, v in summary.items() if k != "inputs"}))
    assert main(["sweep", "comparison", *args, "--reuse", str(plain), "--reuse", str(old), "--dry-run"]) == 0
    assert f"pdp seed 0 run: adopt {old}" in capsys.readouterr().out
    # created_utc keeps whole seconds: a checkpoint written in the second the run began is older
    began = datetime.fromisoformat(summary["provenance"]["created_utc"]).timestamp()
    os.utime(plain / "model.pt", (began + 0.9, began + 0.9))
    assert main(["sweep", "comparison", *args, "--reuse", str(plain), "--reuse", str(old), "--dry-run"]) == 0
    assert f"pdp seed 0 run: adopt {old}" in capsys.readouterr().out
    t = began + 60
    os.utime(plain / "model.pt", (t, t))  # touched after the run began
    assert main(["sweep", "comparison", *args, "--reuse", str(plain), "--reuse", str(old), "--dry-run"]) == 0
    assert "pdp seed 0 run: to do" in capsys.readouterr().out
    assert main(["sweep", "comparison", *args, "--reuse", str(plain), "--reuse", str(same)]) == 0
    assert json.loads((run.out / "sweep_key.json").read_text())["adopted_from"] == str(same)
    cell = json.loads((tmp_path / "tables" / "smoke" / "comparison" / "pdp_seed0.json").read_text())
    assert cell["sweep"]["adopted_from"] == str(same) and cell["rollouts"] == summary["rollouts"]


def test_a_dry_run_before_the_pipeline_lists_every_job_and_what_makes_its_inputs(tmp_path, capsys):
    """On a fresh clone (no dataset, no evaluator) a dry run still lists the sweep's jobs and
    names each missing input with the command that makes it; a real run stops, naming them."""
    args = ["sweep", "comparison", "--data", str(tmp_path / "physgt"), "--evaluator", str(tmp_path / "ev"),
            "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "tables")]  # fmt: skip
    assert main([*args, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert (
        f"needs --data {tmp_path / 'physgt'} (the Phys-GT dataset): made by `harness reproduce --out {tmp_path} --until physgt`"
        in out
    )
    assert f"made by `harness reproduce --out {tmp_path} --until evaluator`" in out
    cells = {c.name for c in read_sweep("comparison").cells}
    listed = {line.split("] ")[1].split(" seed")[0] for line in out.splitlines() if "to do, once" in line}
    assert listed and listed <= cells and "mind" in listed
    assert not (tmp_path / "cache").exists()  # nothing run, nothing written
    from harness.pipeline.sweep import run_sweep

    with pytest.raises(ValueError, match="until evaluator"):
        run_sweep("comparison", data=str(tmp_path / "physgt"), evaluator=str(tmp_path / "ev"),
                  cache=str(tmp_path / "cache"), out=str(tmp_path / "tables"))  # fmt: skip


def test_every_sweep_file_plans_and_the_val_choice_sweeps_share_their_first_training(tmp_path):
    import glob

    for path in sorted(glob.glob(f"{SWEEPS}/*.toml")):
        sweep = read_sweep(path)
        for profile in sweep.profiles:
            assert plan(sweep, profile, tmp_path / "physgt", tmp_path / "evaluator", tmp_path / "cache")
    firsts = set()
    for name in ("mind_choices", "mind_words", "mind_falls"):
        sweep = read_sweep(name)
        assert sweep.profile("cpu")["split"] == "val" and sweep.cells[0].sets == {}
        jobs = plan(sweep, "cpu", tmp_path / "physgt", tmp_path / "evaluator", tmp_path / "cache")
        firsts.add(next(j.key for j in jobs if j.kind == "train" and j.cell.name == sweep.cells[0].name))
        assert len({j.key for j in jobs if j.kind == "train"}) == len(sweep.cells)  # each flip trains
    assert len(firsts) == 1


@pytest.mark.parametrize("name", ["mind_choices_adit", "mind_words_adit", "mind_falls_adit"])
def test_the_rebased_sweeps_judge_their_flips_against_the_adopted_one(tmp_path, name):
    """Every cell of a rebased sweep carries the adopted flip (state_adaln = false), and its
    first cell is the same training and val run as mind_choices' no_state_adaln, so the cache
    holds it once."""
    args = ("cpu", tmp_path / "physgt", tmp_path / "evaluator", tmp_path / "cache")
    sweep = read_sweep(name)
    assert sweep.cells[0].name == "adit" and all(c.sets.get("state_adaln") is False for c in sweep.cells)
    adopted = {j.kind: j.key for j in plan(read_sweep("mind_choices"), *args, only=["no_state_adaln"])}
    first = {j.kind: j.key for j in plan(sweep, *args, only=["adit"])}
    assert first == adopted


def test_the_dagger_rounds_sweep_starts_from_the_rebased_falls_sweeps_round(tmp_path):
    """mind_dagger_rounds judges later DAgger rounds against the first, which is the same
    training and val run as mind_falls_adit's dagger cell; each round trains on its own
    collection at the default's budget."""
    args = ("cpu", tmp_path / "physgt", tmp_path / "evaluator", tmp_path / "cache")
    rounds = read_sweep("mind_dagger_rounds")
    assert [c.data for c in rounds.cells] == ["physgt_d1a", "physgt_d2a"]
    assert rounds.profile("cpu")["split"] == "val"
    first = {j.kind: j.key for j in plan(rounds, *args, only=["dagger1"])}
    assert first == {j.kind: j.key for j in plan(read_sweep("mind_falls_adit"), *args, only=["dagger"])}
    second = [j for j in plan(rounds, *args, only=["dagger2"]) if j.kind == "train"]
    assert second[0].key != first["train"] and "iters" not in " ".join(second[0].argv)


def test_a_cell_with_its_own_collection_trains_and_runs_on_it_and_must_be_based_on_the_sweeps(tmp_path):
    """A cell's ``data`` (a DAgger round, noisier train episodes: a collection beside the sweep's
    --data made with --base of it) is what its training reads, under its own hash, while its
    val run reads the sweep's (the evaluator's own); one not based on the sweep's data is refused, naming the cell; two cells whose data
    does not exist yet do not share a key."""
    base = make_dataset(tmp_path / "physgt")
    more = make_dataset(tmp_path / "physgt_d1", seed=1)
    assert more.data_hash != base.data_hash
    manifest = tmp_path / "physgt_d1" / "manifest.json"
    doc = json.loads(manifest.read_text())
    manifest.write_text(
        json.dumps({**doc, "base": {"path": str(tmp_path / "physgt"), "data_hash": base.data_hash}})
    )
    args = ("smoke", tmp_path / "physgt", tmp_path / "evaluator", tmp_path / "cache")
    jobs = {
        (j.cell.name, j.kind): j for j in plan(read_sweep("mind_falls"), *args, only=["shipped", "dagger"])
    }
    for kind, reads, held in (("train", "physgt_d1", more), ("run", "physgt", base)):
        argv = jobs[("dagger", kind)].argv  # the val run reads the evaluator's own collection
        assert argv[argv.index("--data") + 1] == str(tmp_path / reads)
        assert (jobs[("dagger", kind)].data_hash or base.data_hash) == held.data_hash
        assert jobs[("dagger", kind)].key != jobs[("shipped", kind)].key
    argv = jobs[("shipped", "train")].argv
    assert argv[argv.index("--data") + 1] == str(tmp_path / "physgt")
    manifest.write_text(json.dumps({**doc, "base": {"data_hash": "0123456789abcdef"}}))
    with pytest.raises(ValueError, match=r"cell dagger: .*physgt_d1 was not collected with --base"):
        plan(read_sweep("mind_falls"), *args, only=["dagger"])
    # a second round is collected on the first: the bases are followed back to the sweep's data
    first = make_dataset(tmp_path / "physgt_r1", seed=2)
    for name, on in (("physgt_r1", tmp_path / "physgt"), ("physgt_d1", tmp_path / "physgt_r1")):
        held = json.loads((tmp_path / name / "manifest.json").read_text())
        on_hash = base.data_hash if name == "physgt_r1" else first.data_hash
        (tmp_path / name / "manifest.json").write_text(
            json.dumps({**held, "base": {"path": f"/elsewhere/{on.name}", "data_hash": on_hash}})
        )
    assert any(j.kind == "train" for j in plan(read_sweep("mind_falls"), *args, only=["dagger"]))
    held = json.loads((tmp_path / "physgt_r1" / "manifest.json").read_text())
    (tmp_path / "physgt_r1" / "manifest.json").write_text(
        json.dumps({**held, "base": {"path": "/elsewhere/physgt_r1", "data_hash": first.data_hash}})
    )  # a loop of bases never reaches the sweep's data
    with pytest.raises(ValueError, match=r"bases followed: physgt_d1 <- physgt_r1;"):
        plan(read_sweep("mind_falls"), *args, only=["dagger"])
    absent = [
        j for j in plan(read_sweep("mind_falls_adit"), *args, only=["noise", "dagger"]) if j.kind == "train"
    ]
    assert len(absent) == 2 and all(j.data_hash.startswith("missing ") for j in absent)
    bad = tmp_path / "bad.toml"
    bad.write_text('[[cells]]\nname = "a"\nmethod = "mind"\ndata = "runs/physgt_d1"\n')
    with pytest.raises(ValueError, match="cell a: data must be the name of a directory beside"):
        read_sweep(bad)
