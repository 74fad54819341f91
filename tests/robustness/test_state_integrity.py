"""Serialised FMU states are not trusted: bit flips and crafted states, under the sanitizers
(the sanitized build, the driver and the state layout are in sanitized_states.py)."""

from __future__ import annotations

import pytest
from sanitized_states import (
    BAD_STATES,
    ERROR,
    OK,
    SanitizedFmu,
    build_sanitized,
    crafted,
    dump_state,
    flip_counts,
    load_states,
    run_driver,
)


@pytest.fixture(scope="module")
def sanitized(gearpair, tmp_path_factory) -> SanitizedFmu:
    return build_sanitized(gearpair, tmp_path_factory.mktemp("sanitized"))


@pytest.fixture(scope="module")
def valid_state(sanitized, tmp_path_factory) -> bytes:
    return dump_state(sanitized, tmp_path_factory.mktemp("state") / "valid.bin")


def test_tooth_variants_within_one_tooth_are_accepted(sanitized, valid_state,
                                                       tmp_path) -> None:
    """The tooth mode may differ by one from the tooth of the phase (at a boundary)."""
    paths = []
    for delta in (-1, 1):
        paths.append(tmp_path / f"tooth{delta}.bin")
        paths[-1].write_bytes(crafted(valid_state, m2=lambda n, d=delta: n + d))
    out = run_driver(sanitized, "load", *map(str, paths))
    assert out.count(f"deserialize={OK} set={OK}") == 2, out


def test_the_valid_state_is_accepted_and_steps(sanitized, valid_state, tmp_path) -> None:
    """The control: the unmodified bytes, and the same bytes re-checksummed here."""
    (tmp_path / "a.bin").write_bytes(valid_state)
    (tmp_path / "b.bin").write_bytes(crafted(valid_state))
    assert crafted(valid_state) == valid_state
    out = run_driver(sanitized, "load", str(tmp_path / "a.bin"), str(tmp_path / "b.bin"))
    assert out.count(f"deserialize={OK} set={OK} step={OK}") == 2, out


def test_every_crafted_bad_state_is_refused(sanitized, valid_state, tmp_path) -> None:
    """Each value a setter refuses, each invalid mode, time, flag and size, with a valid
    checksum: fmi2Error with a message from the value checks; the instance then steps from
    where it was (nothing was restored in part)."""
    files = []
    for k, (_, changes) in enumerate(BAD_STATES):
        files.append(tmp_path / f"bad{k}.bin")
        files[-1].write_bytes(crafted(valid_state, **changes))
    results = load_states(sanitized, files)
    assert len(results) == len(BAD_STATES)
    for (name, _), line in zip(BAD_STATES, results, strict=True):
        assert line["deserialize"] == str(ERROR), f"{name}: {line}"
        assert line["after"] == str(OK), f"{name}: the refusal changed the instance: {line}"
        message = line["message"].strip('"')
        assert message.startswith("fmi2DeSerializeFMUstate: "), f"{name}: no message: {line}"
        assert "checksum" not in message, f"{name} failed the checksum, not the value check"


@pytest.mark.parametrize("name", ["alpha", "rtol", "n_max", "mu"])
def test_refusal_messages_name_the_variable(sanitized, valid_state, tmp_path, name) -> None:
    path = tmp_path / "bad.bin"
    path.write_bytes(crafted(valid_state, **{name: -1000.0}))
    line = run_driver(sanitized, "load", str(path))
    assert f"{name} = -1000 is out of range" in line, line


def test_every_single_bit_flip_is_refused_or_harmless(sanitized, valid_state, tmp_path) -> None:
    """All 8 n flips in one process; any flip that were accepted must step without a report.
    CRC-32 detects every single-bit error, so all flips are refused; those in magic, version
    and byte-order mark before the checksum is read."""
    path = tmp_path / "valid.bin"
    path.write_bytes(valid_state)
    counts = flip_counts(sanitized, path)
    out = str(counts)
    assert counts["bits"] == 8 * len(valid_state)
    assert counts["refused"] + counts["accepted"] == counts["bits"]
    assert counts["accepted"] == 0, out
    assert counts["refused_by_checksum"] == counts["bits"] - 8 * (8 + 4 + 4), out
