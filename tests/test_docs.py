"""The documentation agrees with the code: every repository path and every `gearfmu.…` name
that README.md and docs/ mention exists, and every `gearfmu …` command in their shell blocks
is accepted by the command line's parser (options, choices, types), without running it."""

from __future__ import annotations

import importlib
import re
import shlex
from pathlib import Path

import pytest

from gearfmu.cli import _parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
        *sorted(ROOT.glob("system_examples/*/README.md")),
        *sorted(ROOT.glob("fmu_src/**/README.md"))]
TOP = ("gearfmu", "fmu_src", "tests", "benchmarks", "scripts", "system_examples", "sweeps",
       "docs")
PATH = re.compile(r"(?<![\w/.-])((?:" + "|".join(TOP) + r")/[\w./-]*\w)")
NAME = re.compile(r"(?<![\w./])(gearfmu(?:\.[A-Za-z_]\w*)+)")
SHELL_BLOCK = re.compile(r"```(?:sh|bash|console)\n(.*?)```", re.S)


def _ids(items: list[Path]) -> list[str]:
    return [str(p.relative_to(ROOT)) for p in items]


def _resolves(dotted: str) -> bool:
    from gearfmu.host.instance import LOG

    if dotted == LOG.name:  # the FMU messages' Python logger, a name, not a module
        return True
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attribute in parts[i:]:
                obj = getattr(obj, attribute)
        except AttributeError:
            return False
        return True
    return False


@pytest.mark.parametrize("doc", DOCS, ids=_ids(DOCS))
def test_paths_and_names_exist(doc: Path) -> None:
    text = doc.read_text()
    missing = []
    for path in sorted(set(PATH.findall(text))):
        if any(c in path for c in "*<{") or path.startswith(("out/", "dist/")):
            continue
        if not ((ROOT / path).exists() or (ROOT / f"{path}.py").exists()):
            missing.append(path)
    missing += [name for name in sorted(set(NAME.findall(text))) if not _resolves(name)]
    assert not missing, f"{doc.name} mentions what does not exist: {missing}"


def _documented_commands() -> list[tuple[str, list[str]]]:
    commands = []
    for doc in DOCS:
        for block in SHELL_BLOCK.findall(doc.read_text()):
            for line in block.splitlines():
                line = re.sub(r"\s+#.*$", "", line)
                line = re.sub(r"\[[^\]]*\]", "", line)  # optional parts: the rest must parse
                for segment in re.split(r"&&|\|\||;|\|(?!\w)", line):
                    try:
                        words = shlex.split(segment)
                    except ValueError:  # a line of a multi-line command of another program
                        words = segment.split()[:1]
                    if words and Path(words[0]).name == "gearfmu":
                        commands.append((f"{doc.name}: {segment.strip()}", words[1:]))
    return commands


COMMANDS = _documented_commands()


def test_the_docs_document_commands() -> None:
    assert len(COMMANDS) >= 10  # the extraction itself works


@pytest.mark.parametrize(("where", "args"), COMMANDS, ids=[c[0] for c in COMMANDS])
def test_documented_command_parses(where: str, args: list[str]) -> None:
    try:
        _parser().parse_args(args)
    except SystemExit as exc:
        pytest.fail(f"{where}: the parser refuses it (exit {exc.code})")


def test_the_architecture_lists_every_module_and_test_folder() -> None:
    """docs/architecture.md names every module and package of gearfmu and every test
    folder: a new room cannot be added without saying what it is for."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    modules = [p for p in sorted((ROOT / "gearfmu").iterdir())
               if (p.suffix == ".py" and p.name != "__init__.py")
               or (p.is_dir() and (p / "__init__.py").exists())]
    missing = [f"gearfmu/{p.name}" for p in modules
               if f"gearfmu/{p.name}" not in text and f"gearfmu/{p.stem}/" not in text]
    missing += [f"tests/{p.name}" for p in sorted((ROOT / "tests").iterdir())
                if p.is_dir() and p.name != "__pycache__" and f"tests/{p.name}" not in text]
    assert not missing, f"docs/architecture.md does not mention {missing}"
