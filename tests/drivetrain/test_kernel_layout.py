"""The step kernel's C structures and their ctypes mirrors (gearfmu/drivetrain/kernel): the
build compiles a check generated from the mirrors (kernel.layout_check), so a mirror whose
fields are in another order than step_kernel.h's, or of another type, does not build.
A size check alone passes two swapped fields of one type."""

from __future__ import annotations

import ctypes
from pathlib import Path

import pytest

from gearfmu.build import BuildError
from gearfmu.drivetrain import kernel


def test_the_mirrors_match_the_c_structures(tmp_path: Path) -> None:
    assert kernel.build(tmp_path / "cache").is_file()
    check = kernel.layout_check()
    for struct, mirror in (("gk_system", kernel.KernelSystem), ("gk_fmi3", kernel.Fmi3Adapter)):
        for name, *_ in mirror._fields_:
            assert f"offsetof({struct}, {name}) == {getattr(mirror, name).offset}" in check


@pytest.mark.parametrize("mirror", ["KernelSystem", "Fmi3Adapter"])
def test_two_swapped_fields_do_not_build(tmp_path: Path, monkeypatch, mirror: str) -> None:
    fields = list(getattr(kernel, mirror)._fields_)
    # the first two neighbours of one C type: swapping them keeps the size
    k = next(i for i in range(len(fields) - 1) if fields[i][1] is fields[i + 1][1])
    fields[k], fields[k + 1] = fields[k + 1], fields[k]
    swapped = type(mirror, (ctypes.Structure,), {"_fields_": fields})
    assert ctypes.sizeof(swapped) == ctypes.sizeof(getattr(kernel, mirror))
    monkeypatch.setattr(kernel, mirror, swapped)
    with pytest.raises(BuildError, match="in the ctypes mirror"):
        kernel.build(tmp_path / "cache")


def test_the_scheme_names_are_the_kernels() -> None:
    from gearfmu.drivetrain.schemes import DEFAULT_SCHEME, SCHEMES

    assert set(SCHEMES) == set(kernel.SCHEME_CODES) and DEFAULT_SCHEME in SCHEMES


def test_a_constant_of_another_value_does_not_build(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(kernel.C_CONSTANTS, "GK_IMPLICIT", 7)
    with pytest.raises(BuildError, match="GK_IMPLICIT is 7 in the kernel module"):
        kernel.build(tmp_path / "cache")
