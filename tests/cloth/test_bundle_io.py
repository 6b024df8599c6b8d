"""takigi.cloth.bundle_io without the simulation: the checkpoint schedule, the step rule
shared with the viewer (LiveCloth.stepOf) and Python's Run.advance_to, the binary packing,
and the input errors. (The files written and read back, and the viewer stepping them:
tests/browser/test_cloth_live.py.)"""

from __future__ import annotations

import numpy as np
import pytest

from takigi.cloth import bundle_io as bio
from takigi.errors import InputError

DT = 1.0 / 60.0
T0 = -3.0


def _advance_rule(t: float) -> int:
    """takigi.cloth.session.Run.advance_to's loop: step while time < t - 1e-9."""
    k = 0
    while T0 + k * DT < t - 1e-9:
        k += 1
    return k


@pytest.mark.parametrize("t", [0.0, 1e-12, 0.25, 0.5, 1.0 / 3.0, 2.0, 7.123, 106.56666666666666])
def test_last_step_is_the_run_rule(t):
    assert bio.last_step(T0, DT, t) == _advance_rule(t)


def test_schedule_starts_at_the_clip_and_spans_the_hold():
    ks = bio._schedule(T0, DT, 10.0, 2.0, hold_s=4.0)
    assert ks[0] == 180 and abs(T0 + ks[0] * DT) < 1e-12          # the clip's first frame
    assert np.all(np.diff(ks) == 120)                               # every 2 s
    assert T0 + ks[-1] * DT <= 14.0 + 1e-9 < T0 + (ks[-1] + 120) * DT
    assert bio._schedule(T0, DT, 10.0, 0.0) == [180]                # only the start


def test_pack_aligns_and_keeps_values():
    arrays = {"a": np.arange(3, dtype=np.int64), "b": np.array([0.1, -2.5]), "c": np.array([1.5], np.float32)}
    raw, index = bio._pack(arrays)
    for name, a in arrays.items():
        e = index[name]
        assert e["offset"] % 8 == 0
        dt = {"int32": "<i4", "float64": "<f8", "float32": "<f4"}[e["dtype"]]
        np.testing.assert_array_equal(np.frombuffer(raw, dt, e["length"], e["offset"]), a)
    assert index["a"]["dtype"] == "int32" and index["b"]["dtype"] == "float64"


def test_model_arrays_typed_by_their_values():
    out = bio._model_arrays({"pairs": [0, 1, 2], "rest": [0.5, 1.0], "none": []})
    assert out["pairs"].dtype == np.int32 and out["rest"].dtype == np.float64 and out["none"].size == 0


@pytest.mark.parametrize("every", [-1.0, float("nan"), 0.01])
def test_bad_checkpoint_interval_is_an_input_error(tmp_path, every):
    with pytest.raises(InputError, match="cloth checkpoint interval") as e:
        bio.write_cloth(tmp_path, clip=None, every_s=every)
    assert "--cloth-checkpoints" in str(e.value)


def test_a_bundle_without_cloth_is_named(tmp_path):
    (tmp_path / "bundle.json").write_text('{"format": "takigi-bundle", "version": 1}')
    with pytest.raises(InputError, match="no live garment"):
        bio.read_cloth(tmp_path)
