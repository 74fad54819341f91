"""The status shim's call sequence and CRC-32 against the framework's (gearfmu.build.pythonfmu,
fmu_src/pythonfmu_shim/shim_sequence.h, fmu_src/framework/fmu_crc32.h): a framework whose
states of one function change, while the shim's copy does not, does not build the shim; and
the one CRC-32 both use is zlib's, also over two pieces."""

from __future__ import annotations

import os
import shutil
import subprocess
import zlib
from pathlib import Path

import pytest

from gearfmu.build import BuildError
from gearfmu.build import pythonfmu as py
from gearfmu.build.toolchain import find_c_compiler


def _copy(tmp_path: Path) -> tuple[Path, Path]:
    framework = Path(shutil.copytree(py.FRAMEWORK, tmp_path / "framework"))
    shim = tmp_path / "shim"
    shim.mkdir()
    shutil.copy(py.SHIM_SEQUENCE, shim)
    return framework, shim / py.SHIM_SEQUENCE.name


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, f"{old!r} is no longer in {path.name}: adapt the test"
    path.write_text(text.replace(old, new, 1))


def test_the_shims_states_are_the_frameworks_function_by_function() -> None:
    masks, _ = py.framework_sequence()
    allowed, forwarded = py.shim_sequence()
    # every Co-Simulation function the framework gates, the getters and setters through their
    # helpers included, is read; the shim lists each
    assert {"fmi2DoStep", "fmi2GetReal", "fmi2SetString", "fmi2Terminate",
            "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative"} <= set(masks)
    assert set(masks) <= allowed | forwarded and allowed <= set(masks)
    py.check_sequence(find_c_compiler())


@pytest.mark.parametrize(("file", "old", "new", "function"), [
    # an inline set of one function
    ("fmu_fmi2.c", '"fmi2DoStep", FMU_STATE_STEP_COMPLETE)',
     '"fmi2DoStep", FMU_STATE_STEP_COMPLETE | FMU_STATE_STEP_FAILED)', "fmi2DoStep"),
    # a named set, used through the getters' helper
    ("fmu_calls.h", "(FMU_STATE_INIT_MODE | FMU_STATE_STEP_COMPLETE | FMU_STATE_STEP_FAILED |",
     "(FMU_STATE_INIT_MODE | FMU_STATE_STEP_COMPLETE |", "fmi2GetBoolean"),
    # a state's bit
    ("fmu_instance.h", "FMU_STATE_TERMINATED = 1 << 4,", "FMU_STATE_TERMINATED = 1 << 8,",
     "TERMINATED"),
])
def test_a_framework_change_the_shim_does_not_follow_does_not_build(
        tmp_path: Path, file: str, old: str, new: str, function: str) -> None:
    framework, header = _copy(tmp_path)
    _edit(framework / file, old, new)
    with pytest.raises(BuildError, match=function):
        py.check_sequence(find_c_compiler(), framework, header)


def test_a_function_only_one_side_checks_is_refused(tmp_path: Path) -> None:
    framework, header = _copy(tmp_path)
    _edit(header, "#define ALLOWED_fmi2Reset ALL_STATES\n", "")
    with pytest.raises(BuildError, match="lists no ALLOWED_fmi2Reset"):
        py.sequence_check(framework, header)
    framework, header = _copy(tmp_path / "again")
    _edit(framework / "fmu_fmi2.c", '"fmi2Reset", FMU_ALL_STATES', '"fmi2Rest", FMU_ALL_STATES')
    with pytest.raises(BuildError, match=r"fmi2Reset: shim_sequence\.h gives"):
        py.sequence_check(framework, header)


def test_the_shared_crc32_is_zlibs_over_one_and_two_pieces(tmp_path: Path) -> None:
    data = os.urandom(1000)
    program = tmp_path / "crc.c"
    program.write_text(
        '#include <stdio.h>\n#include "fmu_crc32.h"\n'
        "int main(void) {\n    static unsigned char d[1000];\n"
        "    if (fread(d, 1, sizeof d, stdin) != sizeof d) return 1;\n"
        '    printf("%u %u %u\\n", (unsigned)fmu_crc32(0u, d, 1000),\n'
        "           (unsigned)fmu_crc32(fmu_crc32(0u, d, 300), d + 300, 700),\n"
        '           (unsigned)fmu_crc32(0u, d, 0));\n    return 0;\n}\n')
    subprocess.run([*find_c_compiler(), "-std=c99", "-Wall", "-Werror", f"-I{py.FRAMEWORK}",
                    str(program), "-o", str(tmp_path / "crc")], check=True, timeout=120)
    out = subprocess.run([str(tmp_path / "crc")], input=data, capture_output=True, check=True,
                         timeout=60).stdout.split()
    assert [int(v) for v in out] == [zlib.crc32(data), zlib.crc32(data), 0]
