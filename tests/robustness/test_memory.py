"""valgrind memcheck of every native FMU: no invalid access, no definite leak (the runs and
the filter of valgrind's reports are in memcheck.py)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from memcheck import MemcheckReport, memcheck, run_c_host_memcheck, run_fmpy_memcheck_each
from optional_tools import VALGRIND as VALGRIND_TOOL
from optional_tools import require, requires
from robustness_support import current_fmu, native_fmu_paths, unzip_fmu

needs_valgrind = requires(VALGRIND_TOOL)


@needs_valgrind
def test_c_host_under_valgrind(each_native_fmu, helpers, c_host_debug: Path, tmp_path: Path):
    reports = run_c_host_memcheck(each_native_fmu, helpers, c_host_debug, tmp_path)
    for label, r in reports.items():
        assert not r.invalid, f"{label}: invalid accesses in the FMU:\n" + "\n".join(r.invalid)
        assert not r.definitely_lost, f"{label}: definite leaks in the FMU:\n" + "\n".join(
            r.definitely_lost)


@pytest.fixture(scope="module")
def fmpy_memchecks(tmp_path_factory) -> dict[str, MemcheckReport]:
    """The fmpy payload of every native FMU in one Python under valgrind (its start-up under
    memcheck is most of the cost): each FMU's report holds its own library's findings."""
    require(VALGRIND_TOOL)
    fmus = [unzip_fmu(str(current_fmu(p))) for p in native_fmu_paths()]
    return run_fmpy_memcheck_each(fmus, tmp_path_factory.mktemp("fmpy_memcheck"))


@needs_valgrind
def test_fmpy_under_valgrind(each_native_fmu, fmpy_memchecks):
    """Legal and illegal calls through fmpy under memcheck: no invalid access, no definite
    leak, also of an FMU state the host never freed (fmi2FreeInstance releases it: found by
    this check, 692 bytes per state were lost)."""
    r = fmpy_memchecks[each_native_fmu.model_identifier]
    assert r.returncode == 0, f"the payload failed ({r.returncode}):\n{r.log_tail}"
    assert not r.invalid, "invalid accesses in the FMU:\n" + "\n".join(r.invalid)
    assert not r.definitely_lost, "definite leaks in the FMU:\n" + "\n".join(r.definitely_lost)


BROKEN_LIBRARY = r"""
#include <stdlib.h>
int broken(void) {
    int *leak = malloc(40 * sizeof(int));  /* never freed: definitely lost */
    int *p = malloc(4 * sizeof(int));
    p[0] = 1;
    int v = p[4];                          /* invalid read past the block */
    free(p);
    leak = NULL;
    return v;
}
"""
BROKEN_MAIN = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
int main(int argc, char **argv) {
    (void)argc;
    void *lib = dlopen(argv[1], RTLD_NOW);
    if (!lib) return 1;
    int (*f)(void);
    *(void **)(&f) = dlsym(lib, "broken");
    int *own = malloc(8);                  /* leaked by the host: not the library's */
    own = NULL;
    printf("%d\n", f ? f() : -1);
    dlclose(lib);                          /* as hosts do: stacks must still name it */
    return 0;
}
"""


@needs_valgrind
def test_memcheck_filter_sees_errors_of_the_library_only(tmp_path: Path) -> None:
    """The filter used above can fail: a library with a leak and an invalid read is caught,
    and the host's own leak is not blamed on it."""
    gcc = shutil.which("gcc") or "cc"
    (tmp_path / "broken.c").write_text(BROKEN_LIBRARY)
    (tmp_path / "main.c").write_text(BROKEN_MAIN)
    lib, exe = tmp_path / "libbroken.so", tmp_path / "main"
    subprocess.run([gcc, "-O0", "-g", "-shared", "-fPIC", str(tmp_path / "broken.c"), "-o",
                    str(lib)], check=True)
    subprocess.run([gcc, "-O0", "-g", str(tmp_path / "main.c"), "-o", str(exe), "-ldl"],
                   check=True)
    r = memcheck([str(exe), str(lib)], lib, tmp_path)
    assert len(r.invalid) == 1 and "InvalidRead" in r.invalid[0], r.invalid
    assert len(r.definitely_lost) == 1 and r.lost_bytes == 160, r.definitely_lost
    assert r.total_errors == 3  # the host's leak is counted in all, not in the library's


@pytest.fixture(scope="session")
def c_host_debug(tmp_path_factory: pytest.TempPathFactory, helpers) -> Path:
    """The C host without optimisation (clearer valgrind stacks)."""
    return helpers.compile_host(tmp_path_factory.mktemp("c_host_debug"), ("-O0",))
