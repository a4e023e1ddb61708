"""The stale-cache guard (cmd_env._numba_cache) on a scratch package tree."""

from __future__ import annotations

from cmd_env._numba_cache import STAMP_NAME, fingerprint, purge_if_stale


def test_purge_on_source_change_only(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.py").write_text("y = 2\n")
    cache = tmp_path / "sub" / "__pycache__"
    cache.mkdir()
    (cache / "b.f-3.py311.nbi").write_bytes(b"i")
    (cache / "b.f-3.py311.1.nbc").write_bytes(b"c")
    (cache / "b.cpython-311.pyc").write_bytes(b"p")
    assert purge_if_stale(tmp_path) == 2  # no stamp yet: the caches cannot be trusted
    assert (tmp_path / "__pycache__" / STAMP_NAME).read_text() == fingerprint(tmp_path)
    assert (cache / "b.cpython-311.pyc").exists()  # only numba's files
    (cache / "b.g-7.py311.nbi").write_bytes(b"i")
    assert purge_if_stale(tmp_path) == 0 and (cache / "b.g-7.py311.nbi").exists()
    (tmp_path / "a.py").write_text("x = 3\n")  # a callee in another file changed
    assert purge_if_stale(tmp_path) == 1 and not (cache / "b.g-7.py311.nbi").exists()


def test_fingerprint_depends_on_paths_and_contents(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    f1 = fingerprint(tmp_path)
    (tmp_path / "a.py").rename(tmp_path / "b.py")
    f2 = fingerprint(tmp_path)
    (tmp_path / "b.py").write_text("x = 2\n")
    assert len({f1, f2, fingerprint(tmp_path)}) == 3
