"""docs/api.md's worked alpha sweep, executed as written from a folder holding
dist/GearPair.fmu. Oracle: a tooth fault modulates the mesh once per revolution, so the
first-order sideband ratio is numerical noise for the healthy gear and grows with alpha."""

from __future__ import annotations

import itertools
import re
import shutil
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def worked_example() -> str:
    """The last python block of docs/api.md (the alpha sweep)."""
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert blocks, "docs/api.md has no python block"
    return blocks[-1]


def test_alpha_sweep_of_the_api_doc_runs_and_shows_growing_sidebands(
        native_fmu: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    (tmp_path / "dist").mkdir()
    shutil.copy2(native_fmu, tmp_path / "dist" / "GearPair.fmu")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(worked_example(), str(DOC), "exec"), namespace)
    ratios = namespace["ratios"]
    alphas = sorted(ratios)
    assert alphas == [0.0, 0.25, 0.5, 1.0]
    assert ratios[0.0] < 1e-3
    assert all(ratios[a] < ratios[b] for a, b in itertools.pairwise(alphas))
    assert ratios[1.0] > 0.02
    printed = capsys.readouterr().out.strip().splitlines()
    assert len(printed) == 4 and all("sideband ratio" in line for line in printed)
