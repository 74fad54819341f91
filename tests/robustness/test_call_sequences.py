"""Random FMI 2.0 call sequences against every native FMU (the state machine, its model of the
standard and the worker are in call_sequences.py)."""

from __future__ import annotations

import os

from call_sequences import (
    OK,
    REGRESSIONS,
    START,
    TERMINATED,
    FmiModel,
    Worker,
    replay,
    run_machine,
)

MAX_EXAMPLES = int(os.environ.get("ROBUSTNESS_EXAMPLES", "400"))
STEP_COUNT = int(os.environ.get("ROBUSTNESS_STEPS", "40"))


LEGAL_SEQUENCE = [("instantiate", (True,)), ("setup", (0.0, None)), ("enter", ()),
                  ("exit", ()), ("do_step", (1e-3, 0.0, True)), ("get_state", ()),
                  ("do_step", (1e-3, 0.0, True)), ("set_state", (1,)),
                  ("do_step", (0.0, 0.0, True)), ("do_step", (1e-3, 1e-3, True)),
                  ("terminate", ()), ("do_step", (1e-3, 0.0, True)), ("reset", ()),
                  ("free", ())]


def test_random_call_sequences(each_native_fmu, validity_oracle) -> None:
    """Hypothesis plays random FMI call sequences; every status must follow the standard."""
    stats = run_machine(each_native_fmu, validity_oracle, MAX_EXAMPLES, STEP_COUNT)
    assert stats.sequences >= MAX_EXAMPLES and stats.calls > MAX_EXAMPLES


class _WrongModel(FmiModel):
    """A deliberately wrong model of the standard: fmi2Terminate allowed in every state."""

    def terminate(self) -> None:
        reply = self._request({"op": "terminate"}, "fmi2Terminate")
        self._expect("fmi2Terminate", reply["status"], (OK,), "deliberately wrong model")
        self.state = TERMINATED


def test_the_machine_can_fail(each_native_fmu, validity_oracle) -> None:
    """With a wrong model of the standard the machine reports a status mismatch."""
    import pytest

    with pytest.raises(AssertionError, match="prescribes OK"):
        run_machine(each_native_fmu, validity_oracle, 200, 20, model_class=_WrongModel,
                    shrink=False)


def test_regression_sequences(each_native_fmu, validity_oracle) -> None:
    """Sequences that once failed, replayed call by call, and one fixed legal sequence."""
    worker = Worker(each_native_fmu.directory)
    try:
        # the regressions name the gear pair's variables
        gear_pair = each_native_fmu.model_identifier == "GearPair"
        for steps in [*(s for _, s in REGRESSIONS if gear_pair), LEGAL_SEQUENCE]:
            model = FmiModel(worker, each_native_fmu.md, validity_oracle)
            replay(model, steps)
            if model.state != START:
                model.free()
    finally:
        worker.close()
