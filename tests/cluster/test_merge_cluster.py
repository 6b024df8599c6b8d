"""`takigi capture merge --cluster` (issue 26; takigi.capture.distributed): the same store
as one process, a resumed partial store keeps its recorded batches, and the command killed
with its cluster and run again after an image changed merges that batch again. The cluster is an
in-process one (two worker threads: starts in ~1 s) so that tests/cluster starts one
process cluster only (test_fit_cluster.py); what a process cluster adds is pickling the
task's arguments, checked here directly."""

import pickle

import numpy as np
import pytest
import zarr

from takigi.capture.merge import merge_capture
from takigi.capture.store import open_store


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    from takigi.capture.protocol import ogm_protocol
    from takigi.sim import simulate_swatch
    from takigi.sim.capture import simulate_capture
    sw = simulate_swatch("shusu", 16, seed=1)
    return simulate_capture(tmp_path_factory.mktemp("merge") / "cap", swatch=sw, protocol=ogm_protocol(30, 90),
                            quiet=True)


@pytest.fixture(scope="module")
def ref(capture, tmp_path_factory):
    """The one-process merge, batches of 3 lights."""
    out = tmp_path_factory.mktemp("ref") / "ref.zarr"
    return open_store(merge_capture(capture, out, dtype="float32", light_chunk=3, quiet=True))


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0") as c, \
            Client(c) as cl:
        yield cl


def test_cluster_merge_equals_one_process(capture, ref, client, tmp_path):
    got = open_store(merge_capture(capture, tmp_path / "c.zarr", dtype="float32", light_chunk=3, quiet=True,
                                   cluster=client))
    assert got.shape == ref.shape and got.shape[0] > 3            # several batches
    for a in ("obs", "var"):
        np.testing.assert_array_equal(getattr(got, f"_{a}")[:], getattr(ref, f"_{a}")[:], err_msg=a)
    assert got.identity == ref.identity                          # the same batch keys recorded


def test_cluster_merge_resumes_recorded_batches(capture, ref, client, tmp_path):
    """A partial store with batch 0 recorded: the cluster run merges only the others (a
    marker written into batch 0's data survives), and the result is complete."""
    from takigi.capture import merge as merge_mod
    out = tmp_path / "r.zarr"
    calls = []
    real = merge_mod.StoreWriter.write_batch

    def stop_after_first(self, b, obs, var):
        real(self, b, obs, var)
        calls.append(b)
        raise KeyboardInterrupt("test: interrupted after one batch")

    merge_mod.StoreWriter.write_batch = stop_after_first
    try:
        with pytest.raises(KeyboardInterrupt):
            merge_capture(capture, out, dtype="float32", light_chunk=3, quiet=True)
    finally:
        merge_mod.StoreWriter.write_batch = real
    assert calls == [0]
    part = zarr.open_group(str(tmp_path / "r.zarr.partial"), mode="r+")
    assert part.attrs["batches_done"] == [0]
    part["obs"][0, 0, 0, 0] = 12345.0                             # marks batch 0 as the old run's
    store = open_store(merge_capture(capture, out, dtype="float32", light_chunk=3, quiet=True, cluster=client))
    assert store._obs[0, 0, 0, 0] == 12345.0
    np.testing.assert_array_equal(store._obs[3:], ref._obs[3:])   # every other batch written by the workers
    np.testing.assert_array_equal(store._var[:], ref._var[:])


def test_task_arguments_pickle(capture):
    """What a process cluster sends: the manifest and the calibrated sensor survive pickling."""
    from takigi.capture.manifest import load_manifest
    from takigi.capture.merge import _sensor, merge_stack, resolve_response
    m = load_manifest(capture)
    s = _sensor(m, resolve_response(m))
    m2, s2 = pickle.loads(pickle.dumps((m, s)))
    shape = (16, 16, 3)
    for a, b in zip(merge_stack(m, m.stacks[1], s, shape), merge_stack(m2, m2.stacks[1], s2, shape)):
        np.testing.assert_array_equal(a, b)


def _attrs(part):
    """The partial store's attributes, read while another process may be rewriting them."""
    import json
    try:
        return json.loads((part / "zarr.json").read_text()).get("attributes", {})
    except (OSError, ValueError):
        return {}


def test_merge_killed_and_run_again_merges_a_changed_batch_again(capture, ref, client, tmp_path):
    """`takigi capture merge --cluster local:1` SIGKILLed with its cluster (its process group)
    while the worker holds after its second batch; one light of a recorded batch is re-shot
    (its images replaced); the merge run again keeps the other recorded batches, merges the
    changed one again and gives the one-process merge of the changed capture."""
    import shutil

    from held_cli import kill_when_held
    from takigi.capture.manifest import load_manifest
    cap = tmp_path / "cap"
    shutil.copytree(capture, cap)
    out, part = tmp_path / "st.zarr", tmp_path / "st.zarr.partial"
    hooks = tmp_path / "hooks"
    hooks.mkdir()
    (hooks / "hold").write_text("*\n2\n")                 # after this worker's second batch
    args = ["capture", "merge", str(cap), str(out), "--dtype", "float32", "--light-chunk", "3", "--cluster",
            "local:1", "--quiet"]
    # held after its second batch, the first one recorded by the client
    kill_when_held(args, hooks, tmp_path / "stderr.txt",
                   lambda: (hooks / "hold.reached").exists() and bool(_attrs(part).get("batches_done")))
    done = _attrs(part)["batches_done"]
    assert 1 <= len(done) < 4
    b = done[0]
    m = load_manifest(cap)
    for fr in m.stacks[3 * b + 1].frames:                # one light of batch b re-shot: the swatch turned
        from PIL import Image
        im = Image.open(fr.file)
        im.transpose(Image.Transpose.FLIP_LEFT_RIGHT).save(fr.file)
    new = open_store(merge_capture(cap, tmp_path / "new.zarr", dtype="float32", light_chunk=3, quiet=True))
    assert not np.array_equal(new._obs[3 * b + 1], ref._obs[3 * b + 1])     # the re-shot light differs
    # run again (on the in-process cluster: the process cluster's pickling is tested above)
    got = open_store(merge_capture(cap, out, dtype="float32", light_chunk=3, quiet=True, cluster=client))
    for a in ("obs", "var"):
        np.testing.assert_array_equal(getattr(got, f"_{a}")[:], getattr(new, f"_{a}")[:], err_msg=a)
    assert got.identity == new.identity != ref.identity
