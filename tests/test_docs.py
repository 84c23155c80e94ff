"""The README and docs/ stand on their own: every relative link resolves, nothing points
outside the repository, and the README stays a user's page."""

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _pages():
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def test_docs_exist():
    assert (ROOT / "docs").is_dir() and len(_pages()) > 3


@pytest.mark.parametrize("page", _pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    for target in LINK.findall(page.read_text()):
        if re.match(r"^[a-z]+:", target) or target.startswith("#"):
            continue  # a web address or an anchor on the same page
        path = (page.parent / target.split("#", 1)[0]).resolve()
        assert path.exists(), f"{page.relative_to(ROOT)}: link to {target} does not resolve"
        assert ROOT in path.parents or path == ROOT, (
            f"{page.relative_to(ROOT)}: {target} leaves the repository"
        )


def test_nothing_in_the_repository_points_outside_it():
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    marker = "../" + "shared"  # spelt in two pieces so this file does not match itself
    offenders = []
    for name in files.splitlines():
        path = ROOT / name
        if path.suffix in (".pt", ".npz", ".npy", ".parquet", ".png", ".rrd") or not path.is_file():
            continue
        if marker in path.read_text(errors="ignore"):
            offenders.append(name)
    assert not offenders, offenders


def test_readme_is_a_short_user_page():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 150
