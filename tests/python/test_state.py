"""FMU state, reset and several instances of the built .fmu in one process (issue 4, items 5,
6 and 7), through fmpy. All comparisons are bitwise (Reals compared as hex strings).

- save at 0.3 mm, run on to 0.6 mm, restore, run again: identical outputs at every step;
- serialize in this process, restore in a child process: identical outputs;
- truncated, corrupt and random buffers are refused with fmi2Error and a reason;
- a state saved with another structure is restored with it (a state carries its parameters,
  `structure` included), whatever the instance was configured with;
- a serialized state fits into a larger buffer;
- run, fmi2Reset, run gives identical results;
- two instances in one process, stepped alternately, match two single runs.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import textwrap

import pytest

from fmu_helpers import REPO_ROOT
from robustness_helpers import ERROR, LoggedSlave

H = 1e-3
SPEED = 10e-3  # m/s: 0.3 mm after 30 steps of 1 ms
STEPS_TO_0_3_MM = 30
STEPS_0_3_TO_0_6_MM = 30


@pytest.fixture
def cubic(fmu_path):
    s = LoggedSlave(fmu_path)
    s.initialize(structure="cubic_tetrahedral")
    yield s
    s.close()


def test_save_at_0_3_mm_restore_and_rerun_is_bitwise_identical(cubic):
    s = cubic
    s.ramp(STEPS_TO_0_3_MM, speed=SPEED)
    assert s.get("applied_displacement") == pytest.approx(0.3e-3, rel=1e-9)
    saved_at = s.snapshot()
    state = s.fmu.getFMUstate()
    first = s.ramp(STEPS_0_3_TO_0_6_MM, speed=SPEED, record=True)
    assert s.get("applied_displacement") == pytest.approx(0.6e-3, rel=1e-9)
    assert float.fromhex(first[-1]["reaction_force"]) > 0.0
    s.fmu.setFMUstate(state)
    s.time = s.last_successful_time()
    assert s.time == pytest.approx(STEPS_TO_0_3_MM * H, rel=1e-12)
    assert s.snapshot() == saved_at
    second = s.ramp(STEPS_0_3_TO_0_6_MM, speed=SPEED, record=True)
    assert second == first
    # The same snapshot again, through its serialized form in this process.
    restored = s.fmu.deSerializeFMUstate(s.fmu.serializeFMUstate(state))
    s.fmu.setFMUstate(restored)
    s.time = s.last_successful_time()
    assert s.ramp(STEPS_0_3_TO_0_6_MM, speed=SPEED, record=True) == first
    s.fmu.freeFMUstate(state)
    s.fmu.freeFMUstate(restored)


CHILD = textwrap.dedent(
    """
    import json, sys
    sys.path.insert(0, {helpers!r})
    from robustness_helpers import LoggedSlave
    fmu_path, state_file, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
    s = LoggedSlave(fmu_path)
    state = s.fmu.deSerializeFMUstate(open(state_file, "rb").read())
    s.fmu.setFMUstate(state)
    s.time = s.last_successful_time()
    rows = s.ramp(steps, speed={speed!r}, record=True)
    print(json.dumps({{"time": s.time.hex(), "rows": rows}}))
    s.close()
    """
)


def test_serialize_here_restore_in_another_process(fmu_path, cubic, tmp_path):
    s = cubic
    s.ramp(STEPS_TO_0_3_MM, speed=SPEED)
    state = s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUstate(state)
    (tmp_path / "state.bin").write_bytes(blob)
    expected = s.ramp(STEPS_0_3_TO_0_6_MM, speed=SPEED, record=True)
    script = CHILD.format(helpers=str(REPO_ROOT / "tests" / "python"), speed=SPEED)
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            script,
            str(fmu_path),
            str(tmp_path / "state.bin"),
            str(STEPS_0_3_TO_0_6_MM),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    child = json.loads(r.stdout.strip().splitlines()[-1])
    assert float.fromhex(child["time"]) == pytest.approx(s.time, rel=1e-12)
    assert child["rows"] == expected
    s.fmu.freeFMUstate(state)


def test_bad_buffers_are_refused(cubic):
    s = cubic
    s.ramp(3, speed=SPEED)
    before = s.snapshot()
    state = s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUstate(state)
    rng = random.Random(5)
    flipped = bytearray(blob)
    flipped[len(blob) // 2] ^= 0x10
    header_flip = bytearray(blob)
    header_flip[9] ^= 0x01  # the format version
    cases = [
        (blob[: len(blob) // 2], "truncated"),
        (blob[:20], "truncated"),
        (blob[:-1], "truncated"),
        (blob + b"\0\x01", "non-zero byte"),  # zero padding is accepted, not data
        (bytes(flipped), "corrupt"),
        (bytes(header_flip), "format"),
        (os.urandom(len(blob)), "bad magic"),
        (bytes(rng.randrange(256) for _ in range(64)), "bad magic"),
        (b"AGGLOFMU" + os.urandom(200), ""),
        (b"", "truncated"),
    ]
    for buffer, reason in cases:
        if not buffer:
            # fmpy cannot pass an empty buffer; call the C function directly.
            status = s.fmu.dll.fmi2DeSerializeFMUstate(s.fmu.component, None, 0, None)
            assert status == ERROR
            continue
        msg = s.expect_failure(lambda: s.fmu.deSerializeFMUstate(buffer), ERROR, reason)
        assert "fmi2DeSerializeFMUstate" in msg
    # Nothing changed, and the instance goes on.
    assert s.snapshot() == before
    s.ramp(2, speed=SPEED)
    s.assert_finite()
    s.fmu.freeFMUstate(state)


def test_a_state_of_another_structure_brings_its_structure(fmu_path):
    doublet = LoggedSlave(fmu_path)
    cubic = LoggedSlave(fmu_path)
    try:
        doublet.initialize(structure="doublet")
        doublet.ramp(5, speed=SPEED)
        blob = doublet.fmu.serializeFMUstate(doublet.fmu.getFMUstate())
        cubic.initialize(structure="cubic_tetrahedral")
        cubic.ramp(2, speed=SPEED)
        state = cubic.fmu.deSerializeFMUstate(blob)
        cubic.fmu.setFMUstate(state)
        cubic.time = cubic.last_successful_time()
        # The state's parameters replace the instance's, structure included.
        assert cubic.get("structure") == "doublet"
        assert cubic.snapshot() == doublet.snapshot()
        assert cubic.ramp(3, speed=SPEED, record=True) == doublet.ramp(
            3, speed=SPEED, record=True
        )
        # The same into a fresh instance that was never configured.
        other = LoggedSlave(fmu_path)
        try:
            other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
            assert other.get("structure") == "doublet"
        finally:
            other.close()
    finally:
        doublet.close()
        cubic.close()


def test_a_larger_buffer_takes_the_state(cubic):
    """fmi2SerializeFMUstate into a buffer larger than fmi2SerializedFMUstateSize: accepted,
    the state first, zeros after it; the whole buffer deserializes."""
    import ctypes

    s = cubic
    s.ramp(3, speed=SPEED)
    state = s.fmu.getFMUstate()
    exact = s.fmu.serializeFMUstate(state)
    n = len(exact)
    buf = ctypes.create_string_buffer(b"\xab" * (n + 64), n + 64)
    status = s.fmu.dll.fmi2SerializeFMUstate(
        s.fmu.component, state, buf, ctypes.c_size_t(n + 64)
    )
    assert status == 0  # fmi2OK
    data = buf.raw
    assert data[:n] == bytes(exact)
    assert data[n:] == bytes(64)
    restored = s.fmu.deSerializeFMUstate(data)
    s.fmu.setFMUstate(restored)
    s.fmu.freeFMUstate(restored)
    s.fmu.freeFMUstate(state)


def run_cubic(s, steps=20):
    s.initialize(structure="cubic_tetrahedral", bond_youngs_modulus=120e6)
    return [s.snapshot()] + s.ramp(steps, speed=SPEED, record=True)


def test_reset_then_the_same_run_is_bitwise_identical(fmu_path):
    s = LoggedSlave(fmu_path)
    try:
        first = run_cubic(s)
        s.fmu.terminate()
        s.fmu.reset()
        # Back to the start values.
        s.fmu.enterInitializationMode()
        assert s.get("bond_youngs_modulus") == 136e6
        assert s.get("structure") == "cubic_tetrahedral"
        assert s.get("platen_displacement") == 0.0
        s.fmu.reset()
        assert run_cubic(s) == first
        # Reset in the middle of a run, too.
        s.ramp(5, speed=SPEED)
        s.fmu.reset()
        assert run_cubic(s) == first
    finally:
        s.close()


def test_two_instances_interleaved_match_single_runs(fmu_path):
    cases = [
        {"structure": "cubic_tetrahedral"},
        {"structure": "doublet", "doublet_gap": 0.5e-3},
    ]

    def single(params):
        s = LoggedSlave(fmu_path)
        try:
            s.initialize(**params)
            return s.ramp(15, speed=SPEED, record=True)
        finally:
            s.close()

    expected = [single(p) for p in cases]
    assert expected[0] != expected[1]
    # Two instances of the one loaded library (same unzip folder), stepped alternately.
    a = LoggedSlave(fmu_path, name="a")
    b = LoggedSlave(fmu_path, unzip_dir=a.dir, name="b")
    try:
        a.initialize(**cases[0])
        b.initialize(**cases[1])
        rows = ([], [])
        for _ in range(15):
            rows[0].extend(a.ramp(1, speed=SPEED, record=True))
            rows[1].extend(b.ramp(1, speed=SPEED, record=True))
        assert rows[0] == expected[0]
        assert rows[1] == expected[1]
    finally:
        b.close()
        a.close()
