"""docs/condition_monitoring.md's worked example runs as written: the sweep with the sensor
channel and noise, and the scikit-learn classifier printing the confusion matrix over five
fault levels and the accuracy per speed (skipped without scikit-learn: `pip install -e
'.[ml]'`)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "condition_monitoring.md"


def blocks(kind: str) -> list[str]:
    return re.findall(rf"```{kind}\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)


def test_the_classifier_example_runs(native_fmu: Path, tmp_path: Path, monkeypatch,
                                     capsys) -> None:
    pytest.importorskip("sklearn", reason="scikit-learn (pip install -e '.[ml]')")
    config = next(b for b in blocks("toml") if "[lhs]" in b)
    (tmp_path / "fault_classifier.toml").write_text(
        f'fmu = "{native_fmu.as_posix()}"\n{config}', encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(blocks("python")[0], str(DOC), "exec"), namespace)
    printed = capsys.readouterr().out
    matrix = namespace["matrix"]
    assert matrix.shape == (5, 5) and matrix.sum() == 60
    assert len(namespace["accuracy"]) == 3
    assert "overall accuracy" in printed and printed.count("rad/s: accuracy") == 3
    # far better than chance (0.2) over five levels
    assert matrix.trace() / matrix.sum() > 0.6
