"""scripts/mutation.py itself: one known mutant (a sideband shared by two mesh harmonics
counted twice) applied to a temporary copy of the repository is killed by the test written
for it, the unmutated copy passes that test (the baseline), and the working tree is left
untouched (two short pytest runs in the copy: ≈ 10 s on an idle machine).

GEARFMU_MUTATION_CHECK=1 also runs the slower checks: a subset that does not look at the
mutated code lets the mutant survive, and every mutant's original snippet still occurs exactly
once in the code (after a refactoring, update the table of scripts/mutation.py)."""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "mutation.py"
KNOWN = "analysis-shared-sideband-twice"
KILLER = ("tests/physics/test_analysis_oracles.py::test_a_sideband_shared_by_two_harmonics_is_"
          "counted_once",)
ELSEWHERE = ("tests/physics/test_analysis_oracles.py::test_crest_factor_of_a_negative_peak_by_"
             "hand",)
SLOW = pytest.mark.skipif(os.environ.get("GEARFMU_MUTATION_CHECK") != "1",
                          reason="set GEARFMU_MUTATION_CHECK=1 to run the slower checks")


@pytest.fixture(scope="module")
def mutation():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("the mutation script copies a git checkout (Debian package git)")
    spec = importlib.util.spec_from_file_location("gearfmu_mutation_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


def _known(mutation):
    (mutant,) = [mu for mu in mutation.MUTANTS if mu.name == KNOWN]
    if mutation.stale_snippets(ROOT, (mutant,)):
        pytest.skip(f"the code moved on: update mutant {KNOWN} in scripts/mutation.py")
    assert KILLER[0].split("::")[0] in mutant.tests  # the killer is in its own subset
    return mutant


def test_a_known_mutant_is_killed_in_a_copy_and_the_original_passes(mutation) -> None:
    mutant = _known(mutation)
    target = ROOT / mutant.edits[0].path
    before = (target.read_bytes(), target.stat().st_mtime_ns)
    lines: list[str] = []
    (outcome,) = mutation.run_mutants([dataclasses.replace(mutant, tests=KILLER)], 120.0,
                                      log=lines.append)
    assert lines[0].startswith("baseline") and ": passed" in lines[0], lines  # the original
    assert outcome.status == "killed", lines
    assert "test_a_sideband_shared_by_two_harmonics_is_counted_once" in outcome.detail
    assert (target.read_bytes(), target.stat().st_mtime_ns) == before  # never the working tree
    assert mutation.score([outcome]) == (1, 1)
    assert "**Score: 1 of 1 killed (100 %).**" in mutation.render([outcome], 1.0, "test")


@SLOW
def test_a_subset_blind_to_the_mutant_lets_it_survive(mutation) -> None:
    blind = dataclasses.replace(_known(mutation), name="blind", tests=ELSEWHERE)
    (outcome,) = mutation.run_mutants([blind], 120.0, baseline=False, log=lambda _: None)
    assert outcome.status == "survived"
    assert mutation.score([outcome]) == (0, 1)


def test_the_robustness_report_keeps_the_mutation_section(mutation) -> None:
    section = f"{mutation.MUTATION_BEGIN}\n## Mutation testing\nscore\n{mutation.MUTATION_END}"
    regenerated = mutation.kept_section(f"# old\n\n{section}\n", "# Robustness\n\nnew\n")
    assert regenerated.startswith("# Robustness\n\nnew\n") and regenerated.count(section) == 1
    assert mutation.kept_section("# old\n", "# new\n") == "# new\n"


@SLOW
def test_every_mutant_still_applies(mutation) -> None:
    assert mutation.stale_snippets() == []
