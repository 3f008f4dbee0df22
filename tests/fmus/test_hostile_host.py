"""Every FMU kind under a hostile but legal host (and a misusing one), one child process per case.

The host is ``hostile_host.py``: raw FMI calls through ctypes, no FMPy in between. Each case here
asserts, against what the FMI standard asks (FMI 2.0.4 and 3.0, cited per case):

- the status of every call (an error is ``Error``, never ``Fatal`` when the FMU can go on, and
  never ``OK``);
- the message the FMU logged (it names the problem, in the FMU's FMI version, without pythonfmu's
  "Fatal py exception" wrapper);
- the survival of the host: the child exits with code 0 after printing its record (a segfault,
  an abort at exit or a hang fails the case).

The kinds are pythonfmu FMI 2.0 and pythonfmu3 FMI 3.0 (Vehicle and Bridge), the native C
vehicle and the native C bridge (FMI 2.0 and 3.0 each); a new kind is one more entry of
``hostile_host.build_kinds``.
"""

from __future__ import annotations

import pytest

from .hostile_host import CASES, run_case

OK, ERROR, FATAL = 0, 3, 4
KIND_NAMES = ["Vehicle2", "Bridge2", "Vehicle3", "Bridge3", "VehicleNative2", "VehicleNative3",
              "BridgeNative2", "BridgeNative3"]


@pytest.fixture(scope="module")
def kinds(fmu_kinds):
    return fmu_kinds


def _run(kinds, name, case, tmp_path):
    if name not in kinds:
        pytest.skip(f"{name} was not built (no C toolchain)")
    kind = kinds[name]
    rc, out, err = run_case(kind, case, tmp_path)
    assert rc == 0, f"the host died: exit code {rc}\n{err[-3000:]}"
    assert out is not None, err[-3000:]
    return kind, out["steps"], out["messages"], out["result"]


def _statuses(steps, call):
    return [s for c, s in steps if c == call]


def _error_texts(messages):
    return [text for status, text in messages if status >= ERROR]


def _assert_truthful(kind, messages):
    """No FMU message carries pythonfmu's wrapper, and an FMI 3 FMU speaks FMI 3."""
    for status, text in messages:
        assert "Fatal py exception" not in text and "PyObject_CallMethod" not in text, text
        if kind.fmi == 3:
            assert "fmi2" not in text and "FMI 2.0" not in text, text
    assert all(status != FATAL for status, _ in messages), messages


@pytest.mark.parametrize("name", KIND_NAMES)
def test_step_from_the_wrong_communication_point_is_an_error(kinds, name, tmp_path):
    """FMI 2.0.4 §4.2.2 (and fmi3DoStep in FMI 3.0): currentCommunicationPoint must equal the end of the
    previous step. doStep(0.5) at FMU time 0.001 → Error naming both times; the next correct
    step is OK (the instance was not lost)."""
    kind, steps, messages, _ = _run(kinds, name, "step_from_wrong_point", tmp_path)
    assert _statuses(steps, "doStep") == [OK, ERROR, OK]
    (text,) = _error_texts(messages)
    assert "currentCommunicationPoint 0.5 s" in text and "0.001 s" in text, text
    _assert_truthful(kind, messages)


@pytest.mark.parametrize("name", KIND_NAMES)
def test_first_step_must_start_at_the_start_time(kinds, name, tmp_path):
    """Start time 5 s (fmi2SetupExperiment / fmi3EnterInitializationMode), then doStep(0) →
    Error naming the start time; doStep(5) → OK."""
    kind, steps, messages, _ = _run(kinds, name, "step_before_start", tmp_path)
    assert _statuses(steps, "doStep") == [ERROR, OK]
    (text,) = _error_texts(messages)
    assert "currentCommunicationPoint 0" in text and "time 5" in text, text
    _assert_truthful(kind, messages)


@pytest.mark.parametrize("name", KIND_NAMES)
def test_the_error_path_ends_without_a_crash(kinds, name, tmp_path):
    """The exit-corruption reproducer's path: a refused step, terminate, free, exit (stdout and
    stderr piped)."""
    kind, steps, messages, _ = _run(kinds, name, "error_path", tmp_path)
    assert _statuses(steps, "doStep") == [OK, ERROR]
    assert _statuses(steps, "terminate") == [OK]
    _assert_truthful(kind, messages)


@pytest.mark.parametrize("name", KIND_NAMES)
def test_garbage_state_bytes_are_an_error_and_the_instance_survives(kinds, name, tmp_path):
    """16 bytes that no FMU serialized: deserialize → Error "size 16 is not a state of this
    FMU"; the instance then steps and frees normally."""
    kind, steps, messages, _ = _run(kinds, name, "garbage_state", tmp_path)
    assert _statuses(steps, "deserializeFMUState") == [ERROR]
    assert _statuses(steps, "doStep") == [OK]
    (text,) = _error_texts(messages)
    assert "size 16 is not a state of this FMU" in text, text
    _assert_truthful(kind, messages)


@pytest.mark.parametrize("name", KIND_NAMES)
def test_serialized_state_round_trip_repeats_the_step(kinds, name, tmp_path):
    """Serialize after step 1, step, deserialize + set, step again: the outputs equal the first
    time exactly (canSerializeFMUstate is true, so it must work)."""
    kind, steps, messages, result = _run(kinds, name, "state_round_trip", tmp_path)
    assert all(s == OK for c, s in steps if s is not None and c != "instantiate"), steps
    assert result == {"equal": True}
    assert not _error_texts(messages)


@pytest.mark.parametrize("form", ["file_slash", "file_localhost", "file_triple", "path"])
@pytest.mark.parametrize("name", KIND_NAMES)
def test_every_resource_location_form_is_accepted(kinds, name, form, tmp_path):
    """FMI 2.0.4 §2.1.5: fmuResourceLocation is a file URI, and file:/path, file:///path and
    file://localhost/path must be accepted; FMI 3.0 passes a path (accepted by both guards)."""
    kind, steps, messages, _ = _run(kinds, name, f"resources_{form}", tmp_path)
    assert steps[0] == ["instantiate", True], messages
    assert _statuses(steps, "doStep") == [OK]
    assert not _error_texts(messages)


@pytest.mark.parametrize("name", KIND_NAMES)
def test_a_missing_resources_folder_fails_instantiation_with_a_message(kinds, name, tmp_path):
    """A resources folder that does not exist (or was deleted): NULL and a message naming it for
    the pythonfmu FMUs, which need it; the native vehicle runs without one."""
    for case in ("resources_missing", "missing_resources_folder"):
        kind, steps, messages, _ = _run(kinds, name, case, tmp_path)
        if kind.needs_resources:
            assert steps == [["instantiate", False]]
            (text,) = _error_texts(messages)
            assert "resources folder" in text or "resources" in text, text
        else:
            assert steps[0] == ["instantiate", True]
        _assert_truthful(kind, messages)


@pytest.mark.parametrize("name", KIND_NAMES)
def test_a_wrong_guid_is_refused(kinds, name, tmp_path):
    """FMI 2.0.4 §2.1.5 (fmuGUID), and fmi3InstantiateCoSimulation (instantiationToken): the FMU checks that the
    host read its own model description. Another token → NULL and a message."""
    kind, steps, messages, _ = _run(kinds, name, "wrong_guid", tmp_path)
    assert steps == [["instantiate", False]]
    (text,) = _error_texts(messages)
    assert "{00000000-0000-0000-0000-000000000000}" in text or "GUID" in text, text


@pytest.mark.parametrize("name", KIND_NAMES)
def test_double_free_is_survived(kinds, name, tmp_path):
    """Undefined by the standard; the FMU can tell (it knows its live instances): no crash."""
    _run(kinds, name, "double_free", tmp_path)


@pytest.mark.parametrize("name", KIND_NAMES)
def test_calls_after_free_are_errors(kinds, name, tmp_path):
    """Undefined by the standard; the FMU can tell: Error, never OK, and no crash."""
    _, steps, _, _ = _run(kinds, name, "call_after_free", tmp_path)
    assert _statuses(steps, "doStep") == [ERROR]
    assert _statuses(steps, "getReal") == [ERROR]
    assert _statuses(steps, "terminate") == [ERROR]


@pytest.mark.parametrize("name", KIND_NAMES)
def test_null_value_reference_arrays_are_errors(kinds, name, tmp_path):
    """get/set with a NULL value-reference array and n = 3: Error with a message, and the
    instance still steps."""
    kind, steps, messages, _ = _run(kinds, name, "null_value_references", tmp_path)
    assert _statuses(steps, "getReal") == [ERROR]
    assert _statuses(steps, "setReal") == [ERROR]
    assert _statuses(steps, "doStep") == [OK]
    texts = _error_texts(messages)
    assert len(texts) == 2 and all("NULL" in t for t in texts), texts
    _assert_truthful(kind, messages)


def test_every_case_is_asserted():
    """Each case of the host is used by a test above (a new case needs its assertions)."""
    import inspect
    import sys

    source = inspect.getsource(sys.modules[__name__])
    for case in CASES:
        family = case.split("_")[0] if case.startswith("resources_") else case
        assert f'"{family}' in source or f"'{family}" in source, case


@pytest.mark.parametrize("name", ["VehicleNative3", "BridgeNative3"])
def test_native_fmi3_misuse_is_fmi3Error_naming_the_variable(kinds, name, tmp_path):
    """FMI 3.0 §2.2.4 (a recoverable error is fmi3Error, the instance stays usable) through raw
    fmi3 calls on the native FMUs: a bad parameter at fmi3ExitInitializationMode, a fixed
    parameter after initialization, NaN, an output, the independent variable, an unknown value
    reference, the wrong type (Float32, Int32, Float64 for an Int32), nValues ≠ nValueReferences,
    event mode, a directional derivative, a negative step, NULL output flags. Each is Error (never
    Fatal) with a message naming the variable or the call, the instance then steps, time reads
    the FMU's time, and Model Exchange or event-mode instantiations are NULL with a message."""
    kind, steps, messages, result = _run(kinds, name, "fmi3_misuse", tmp_path)
    labels = result["labels"]
    bounds = [i for _, i in labels] + [len(steps)]
    segments = {text: [s for _, s in steps[a:b]] for (text, _), a, b in zip(labels, bounds,
                                                                          bounds[1:])}
    first, *others = labels
    assert segments[first[0]] == [OK, ERROR, OK, OK, OK], segments  # set, exit, reset, init
    for text, _ in others[:-1]:
        assert segments[text] == [ERROR], (text, segments[text])
    assert segments["steps on"] == [OK, OK, None]  # doStep, getReal, freeInstance
    assert result["time"] == pytest.approx(1e-3, rel=1e-12)
    assert result["model_exchange"] is False and result["event_mode"] is False
    texts = _error_texts(messages)
    named = [text.split(" ")[-1] if text.startswith(("bad", "fixed", "non-finite", "output"))
             else None for text, _ in labels]
    expected = [n for n in named if n] + ["time", "99999"]
    for word, text in zip(expected, texts[:len(expected)]):
        assert word in text, (word, text)
    tail = texts[len(expected):]
    inp = labels[2][0].split(" ")[-1]
    assert inp in tail[0] and "Float32" in tail[0], tail
    assert inp in tail[1] and "Int32" in tail[1], tail
    if name == "BridgeNative3":
        assert "n_spans is an Int32 variable, not Float64" in tail[2], tail
        tail = tail[1:]
    assert "nValues" in tail[2] and "fmi3EnterEventMode" in tail[3], tail
    assert "fmi3GetDirectionalDerivative" in tail[4] and "communicationStepSize" in tail[5], tail
    assert "NULL" in tail[6] and "co-simulation only" in tail[7] and "eventModeUsed" in tail[8]
    assert len(tail) == 9, tail
    _assert_truthful(kind, messages)
