"""docs/python.md's walkthrough is a test: its ```python blocks run in order, in a scratch
folder, with the CLI of this workspace as NAVCAL_BIN (matplotlib's Agg backend)."""

import os
import re

import pytest

from conftest import ROOT, navcal_bin


def test_python_md_walkthrough_runs(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib", reason="matplotlib is not installed")
    text = (ROOT / "docs" / "python.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 4
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("NAVCAL_BIN", navcal_bin())
    monkeypatch.setenv("MPLBACKEND", "Agg")
    scope = {"__name__": "__walkthrough__"}
    for i, code in enumerate(blocks):
        exec(compile(code, f"docs/python.md block {i + 1}", "exec"), scope)
    assert (tmp_path / "focal_plane_map.png").stat().st_size > 1000
    assert scope["cal"].verdict["status"] == "converged"
