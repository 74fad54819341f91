"""gearfmu.simulate.simulate leaves fmpy's native logger proxy pointing at live code.

fmpy's simulate_fmu(logger=...) makes the given logger the target of the proxy (one global of
fmpy's logging library, also serving every instance made with fmpy's default callbacks) and
frees it on return. Before the fix, the next message of a default-callbacks instance called
freed code: this script crashed with SIGSEGV (rc 139), and rare segfaults of the test process
came from it. Run in a child process, so that a regression cannot take the test run down."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

SCRIPT = textwrap.dedent("""
    import gc, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    from gearfmu.simulate import Experiment, simulate

    fmu = sys.argv[1]
    simulate(fmu, Experiment(stop_time=0.01))
    gc.collect()
    junk = [bytearray(64) for _ in range(100000)]  # reuse what was freed
    md = read_model_description(fmu)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="after")
    slave.instantiate()  # fmpy's default callbacks: their logger is the proxy
    try:
        slave.setReal([999], [1.0])
    except FMICallException:
        print("refused")
    slave.freeInstance()
""")


def test_a_default_callbacks_instance_logs_after_simulate(native_fmu: Path) -> None:
    child = subprocess.run([sys.executable, "-c", SCRIPT, str(native_fmu)],
                           capture_output=True, text=True, timeout=120)
    assert child.returncode == 0, (child.returncode, child.stderr[-2000:])
    # fmpy's own printLogMessage got the FMU's message, then the call was refused
    assert "[ERROR] fmi2SetReal: unknown value reference 999" in child.stdout, child.stdout
    assert child.stdout.rstrip().endswith("refused")
