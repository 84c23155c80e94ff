"""harness.io's content hashes: a checkpoint is a file or a directory (an outside method's),
and `harness run` records either by content."""

import shutil

from harness.io import sha256_file, sha256_path


def test_a_directory_hashes_by_its_files_and_a_file_by_its_bytes(tmp_path):
    a = tmp_path / "a"
    (a / "sub").mkdir(parents=True)
    (a / "w.bin").write_bytes(b"weights")
    (a / "sub" / "c.json").write_text("{}")
    assert sha256_path(a / "w.bin") == sha256_file(a / "w.bin")
    b = tmp_path / "b"
    shutil.copytree(a, b)
    assert sha256_path(a) == sha256_path(b)  # where it lies does not count
    (b / "sub" / "c.json").write_text('{"x": 1}')
    assert sha256_path(a) != sha256_path(b)
    shutil.copytree(a, tmp_path / "c")
    (tmp_path / "c" / "sub" / "c.json").rename(tmp_path / "c" / "c.json")  # same bytes, another name
    assert sha256_path(a) != sha256_path(tmp_path / "c")
