"""The aarch64-linux binary of the FMI 3.0 variant, run under qemu-user (Debian's `qemu-user`,
installed by .ci/run with the cross compiler), against the x86_64-linux binary of the same FMU:
the same C host (fmi3_host.c, compiled for each) drives both; the records of x must agree
within 1e-9 b (cases 1 and 2, alpha = 1).
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from optional_tools import AARCH64_GCC, QEMU_AARCH64, require

from gearfmu.build import fmi_include_dir
from gearfmu.build.native import fmi3_path
from gearfmu.physics import GearParameters

HERE = Path(__file__).resolve().parent
P = GearParameters()
CASES = {"case1": (0.3, 1.0, 0.05), "case2": (0.7, 1.0, 0.0)}
CROSS, QEMU = "aarch64-linux-gnu-gcc", "qemu-aarch64"
SYSROOT = "/usr/aarch64-linux-gnu"  # Debian's libc6-arm64-cross


@pytest.fixture(scope="module")
def unzipped(built, dist, tmp_path_factory: pytest.TempPathFactory) -> Path:
    require(AARCH64_GCC, QEMU_AARCH64)
    built("GearPair")
    root = tmp_path_factory.mktemp("GearPair_fmi3_arm")
    with zipfile.ZipFile(fmi3_path(dist, "GearPair")) as zf:
        zf.extractall(root)
    return root


@pytest.fixture(scope="module")
def hosts(tmp_path_factory: pytest.TempPathFactory, unzipped: Path) -> dict[str, list[str]]:
    out = tmp_path_factory.mktemp("fmi3_host")
    commands = {}
    for name, compiler, prefix in (("x86_64-linux", "gcc", []),
                                   ("aarch64-linux", CROSS, [QEMU, "-L", SYSROOT])):
        exe = out / f"fmi3_host_{name}"
        subprocess.run([compiler, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
                        f"-I{fmi_include_dir()}", str(HERE / "fmi3_host.c"), "-o", str(exe),
                        "-ldl"], check=True, capture_output=True, text=True)
        commands[name] = [*prefix, str(exe)]
    return commands


def _record(command: list[str], fmu_dir: Path, platform: str, case: str) -> np.ndarray:
    md = read_model_description(str(fmu_dir))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    omega_bar, alpha, mu = CASES[case]
    values = {"omega_p0": P.omega_p_for(omega_bar), "alpha": alpha, "mu": mu, "rtol": 1e-10}
    result = subprocess.run(
        [*command, str(fmu_dir / "binaries" / platform / "GearPair.so"), md.guid, "300", "1e-4",
         str(vr["x"]), *(f"{vr[n]}={v!r}" for n, v in values.items())],
        capture_output=True, text=True, check=False, timeout=600)
    assert result.returncode == 0, result.stderr
    return np.loadtxt(result.stdout.splitlines())


@pytest.mark.parametrize("case", list(CASES))
def test_aarch64_agrees_with_x86_64(hosts: dict, unzipped: Path, case: str) -> None:
    native = _record(hosts["x86_64-linux"], unzipped, "x86_64-linux", case)
    arm = _record(hosts["aarch64-linux"], unzipped, "aarch64-linux", case)
    assert native.shape == arm.shape == (301, 2)
    assert np.array_equal(native[:, 0], arm[:, 0])
    assert np.max(np.abs(native[:, 1] - arm[:, 1])) < 1e-9 * P.b
