"""The fingerprint changes when, and only when, declared code, a significant parameter or an upstream changes."""

from __future__ import annotations

from pathlib import Path

import pytest

from stores.fingerprint import canonical_json, fingerprint
from tasks.code_deps import code_digest


def _fp(base: Path, params: dict, upstream: dict, files=("a.py",), version: int = 1, stage: str = "s") -> str:
    return fingerprint(stage, version, code_digest(files, base), params, upstream)


@pytest.fixture()
def src(tmp_path: Path) -> Path:
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "b.py").write_text("y = 2\n")
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "m.py").write_text("z = 3\n")
    return tmp_path


def test_same_inputs_same_fingerprint(src: Path) -> None:
    assert _fp(src, {"n": 1, "m": [1, 2]}, {"u": "abc"}) == _fp(src, {"m": [1, 2], "n": 1}, {"u": "abc"})


def test_declared_code_changes_fingerprint(src: Path) -> None:
    before = _fp(src, {"n": 1}, {})
    (src / "a.py").write_text("x = 1  # edited\n")
    assert _fp(src, {"n": 1}, {}) != before


def test_undeclared_code_does_not(src: Path) -> None:
    before = _fp(src, {"n": 1}, {})
    (src / "b.py").write_text("y = 3\n")
    assert _fp(src, {"n": 1}, {}) == before


def test_folder_declared_code(src: Path) -> None:
    before = _fp(src, {}, {}, files=("pkg",))
    (src / "pkg" / "new.py").write_text("w = 0\n")
    assert _fp(src, {}, {}, files=("pkg",)) != before


def test_mtime_alone_does_not_change_it(src: Path) -> None:
    import os

    before = _fp(src, {}, {})
    os.utime(src / "a.py", (1, 1))
    assert _fp(src, {}, {}) == before


def test_params_upstream_version_stage(src: Path) -> None:
    base = _fp(src, {"n": 1}, {"u": "abc"})
    assert _fp(src, {"n": 2}, {"u": "abc"}) != base
    assert _fp(src, {"n": 1, "k": 0}, {"u": "abc"}) != base
    assert _fp(src, {"n": 1}, {"u": "abd"}) != base
    assert _fp(src, {"n": 1}, {"u": "abc"}, version=2) != base
    assert _fp(src, {"n": 1}, {"u": "abc"}, stage="t") != base


def test_canonical_json() -> None:
    assert canonical_json({"b": 1.0, "a": (1, 2)}) == '{"a":[1,2],"b":1}'
    with pytest.raises(ValueError):
        canonical_json({"x": float("nan")})
    with pytest.raises(TypeError):
        canonical_json({"x": object()})


def test_missing_declared_file(src: Path) -> None:
    with pytest.raises(FileNotFoundError):
        code_digest(["nope.py"], src)
