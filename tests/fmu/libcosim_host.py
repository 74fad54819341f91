"""Run FMUs side by side in libcosim (the Open Simulation Platform's C++ host), for tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


def run_libcosim(fmus: dict[str, Path], start_values: dict[str, float | int], step: float,
                 steps: int, outputs: list[str]) -> dict[str, dict[str, np.ndarray]]:
    """Step every FMU of `fmus` (label → path) in one libcosim execution with the same start
    values; returns per label the sample times and the named outputs after each step."""
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    execution = CosimExecution.from_step_size(round(step * 1e9))
    slaves = {}
    for label, fmu in fmus.items():
        index = execution.add_local_slave(CosimLocalSlave(str(fmu), f"gear_{label}"))
        assert index >= 0
        variables = {v.name.decode(): v for v in execution.slave_variables(index)}
        for name, value in start_values.items():
            v = variables[name]
            if CosimVariableType(v.type) == CosimVariableType.INTEGER:
                assert execution.integer_initial_value(index, v.reference, int(value))
            else:
                assert execution.real_initial_value(index, v.reference, float(value))
        reals = [n for n in outputs
                 if CosimVariableType(variables[n].type) == CosimVariableType.REAL]
        integers = [n for n in outputs if n not in reals]
        slaves[label] = (index, [variables[n].reference for n in reals], reals,
                         [variables[n].reference for n in integers], integers)
    observer = CosimObserver.create_last_value()
    assert execution.add_observer(observer)
    samples = {label: {name: [] for name in ("time", *outputs)} for label in fmus}
    for _ in range(steps):
        assert execution.step(), "libcosim step failed"
        now = execution.status().current_time * 1e-9
        for label, (index, real_refs, reals, int_refs, integers) in slaves.items():
            rows = samples[label]
            rows["time"].append(now)
            if reals:
                for name, value in zip(reals, observer.last_real_values(index, real_refs),
                                       strict=True):
                    rows[name].append(value)
            if integers:
                for name, value in zip(integers, observer.last_integer_values(index, int_refs),
                                       strict=True):
                    rows[name].append(value)
    return {label: {name: np.asarray(v, dtype=float) for name, v in rows.items()}
            for label, rows in samples.items()}
