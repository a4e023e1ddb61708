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


def test_sibling_trees_compiled_against_the_package_are_purged_with_it(tmp_path):
    """``baselines`` / ``agents`` kernels call the package's: an edit in either tree purges both."""
    pkg, sib = tmp_path / "pkg", tmp_path / "sib"
    for t in (pkg, sib):
        (t / "__pycache__").mkdir(parents=True)
        (t / "m.py").write_text("x = 1\n")
    purge_if_stale(pkg, also=[sib])
    for t in (pkg, sib):
        (t / "__pycache__" / "m.f-1.py311.nbi").write_bytes(b"i")
    assert purge_if_stale(pkg, also=[sib]) == 0
    (pkg / "m.py").write_text("x = 2\n")  # the callee changed: the sibling's caller is stale too
    assert purge_if_stale(pkg, also=[sib]) == 2
    (sib / "__pycache__" / "m.f-1.py311.nbi").write_bytes(b"i")
    (sib / "m.py").write_text("y = 1\n")
    assert purge_if_stale(pkg, also=[sib]) == 1
    assert purge_if_stale(pkg, also=[sib]) == 0
