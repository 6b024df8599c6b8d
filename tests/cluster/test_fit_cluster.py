"""`takigi fit --cluster` (issue 26; takigi.fit.distributed, docs/cluster.md): the same
material as one process, a worker SIGKILLed mid-fit, the command killed with its cluster and
run again, the fit's resume honoured, clear errors for a scheduler that cannot be reached and
a store or output the workers cannot read. Two process clusters are started (local:2 in
the worker-kill test, local:1 in the killed command's subprocess), the rest run in-process
clusters or none. Faults are placed by takigi.cluster.test_hook (TAKIGI_TEST_HOOKS)."""

import shutil
import socket
import time

import numpy as np
import pytest

from held_cli import kill_when_held
from takigi.capture.store import StoreWriter, open_store
from takigi.cli import main
from takigi.errors import InputError
from takigi.fit import fit
from takigi.fit.distributed import fit_block, group_by_block
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
from takigi.material_io import read_material

LD = ogm_light_dirs(theta_step=15.0, phi_step=30.0)     # 72 lights
MAPS = ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y", "residual", "flags", "converged")


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A committed 32 x 32 store chunked 16 x 16: fit tiles of 8 make 4 read blocks of 4 tiles."""
    rng = np.random.default_rng(3)
    cap = render(random_parameters((32, 32), rng), LD, rng=rng)
    L, H, W, _ = cap.shape
    path = tmp_path_factory.mktemp("cluster") / "s.zarr"
    w = StoreWriter(path, cap.light_dirs, cap.view_dirs, H, W, dtype="float32", tile=16, light_chunk=L,
                    batch_keys=lambda lc: ["capture for the cluster test"])
    w.write_batch(0, cap.observations, cap.variance)
    return open_store(w.commit())


@pytest.fixture(scope="module")
def ref(store, tmp_path_factory):
    """The one-process fit (tile 8, 2 lobes) every cluster run is held to, bit for bit. On a
    cold numba cache this process compiles the kernels and the workers load them from the
    cache; that the two run the same machine code is part of what is tested
    (takigi.fit.linkage; docs/cluster.md, "Same code in every process")."""
    out = tmp_path_factory.mktemp("ref") / "ref"
    fit(store, out=out, tile=8, quiet=True, lobes=2)
    return read_material(out)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_tasks_are_the_store_blocks():
    from takigi.capture.blocks import iter_tiles_by_block
    tiles = list(iter_tiles_by_block(32, 40, 8, 16))
    groups = group_by_block(tiles, 16, 8)
    assert len(groups) == 2 * 3                       # 16 x 16 blocks of a 32 x 40 image
    assert sorted(t for g in groups for t in g) == sorted(tiles)
    for g in groups:                                  # every tile of a task inside one block
        assert len({(t[0] // 16, t[2] // 16) for t in g}) == 1
    assert len(group_by_block(tiles, None, 8)) == len(tiles)


def test_local_cluster_resumes_survives_a_killed_worker_and_equals_one_process(store, ref, tmp_path, capsys,
                                                                             monkeypatch):
    """The worker fitting the last block is SIGKILLed after its first tile, once the other
    worker has finished everything else and the Active Memory Manager (every 0.1 s here) has
    dropped the other copy of the light set: the killed worker held its last copy. With the
    light set scattered, the scheduler then forgot the rerun task ("cancelled for reason:
    already forgotten", the failure seen under load); shared as a task's result
    (takigi.cluster.share) it is computed again and the fit goes on."""
    import dask
    import distributed  # noqa: F401  (its config defaults, which dask.config.set below then overrides)
    out = tmp_path / "mat"
    # an interrupted single-process fit leaves 3 of the 16 tiles; the cluster run resumes it
    with pytest.raises(KeyboardInterrupt):
        fit(store, out=out, tile=8, quiet=True, lobes=2, _stop_after_tiles=3)
    # the worker fitting block (16, 16) is SIGKILLed after writing its first tile when the
    # other 12 are on disk (takigi.fit.distributed._test_hook; the workers inherit this
    # environment)
    hooks = tmp_path / "hooks"
    hooks.mkdir()
    (hooks / "kill").write_text(f"{tmp_path / 'mat.partial' / 'tiles' / '16_16.npz'}\n13\n")
    monkeypatch.setenv("TAKIGI_TEST_HOOKS", str(hooks))
    with dask.config.set({"distributed.scheduler.active-memory-manager.interval": "100ms"}):
        rc = main(["fit", str(store.path), "-o", str(out), "--tile", "8", "--lobes", "2", "--cluster", "local:2",
                   "-q"])
    assert rc == 0, capsys.readouterr().err
    mat = read_material(out)
    s = mat.metadata["summary"]
    assert (s["tiles_resumed"], s["tiles_fitted_this_run"]) == (3, 13)
    assert (s["cluster"]["workers"], s["cluster"]["tasks"]) == (2, 4)     # the 4 blocks, the first partly done
    assert (hooks / "kill.done").is_file()            # a worker was killed; its task ran again
    assert s["cluster"]["worker_peak_rss_max"] > 50e6  # a worker process's resident set (an interpreter + numba)
    _assert_same(mat, ref)
    assert not (tmp_path / "mat.partial").exists()


def _assert_same(mat, ref):
    for k in MAPS:                                    # bit for bit, NaN where the reference has NaN
        np.testing.assert_array_equal(getattr(mat, k), getattr(ref, k), err_msg=k)
    assert mat.extra_lobes is not None and ref.extra_lobes is not None
    for k in ("rho_s", "normal", "sigma_x"):
        np.testing.assert_array_equal(np.asarray(getattr(mat.extra_lobes, k)),
                                      np.asarray(getattr(ref.extra_lobes, k)), err_msg=f"extra {k}")


def test_the_command_killed_and_run_again_resumes(store, ref, tmp_path, capsys, monkeypatch):
    """`takigi fit --cluster local:1` SIGKILLed, with the scheduler and the worker it started
    (its process group), while the worker holds after the first block's second tile; the same
    fit run again resumes from the tiles on disk and writes the one-process material."""
    out = tmp_path / "mat"
    hooks = tmp_path / "hooks"
    hooks.mkdir()
    (hooks / "hold").write_text(f"{tmp_path / 'mat.partial' / 'tiles' / '0_8.npz'}\n")
    args = ["fit", str(store.path), "-o", str(out), "--tile", "8", "--lobes", "2", "--cluster", "local:1", "-q"]
    kill_when_held(args, hooks, tmp_path / "stderr.txt", lambda: (hooks / "hold.reached").exists())
    # the worker runs its tasks in an order of its own: the first block's two tiles and any
    # blocks it finished before it
    tiles = {p.name for p in (tmp_path / "mat.partial" / "tiles").iterdir()}
    assert {"0_0.npz", "0_8.npz"} <= tiles and len(tiles) < 16 and len(tiles) % 4 == 2, tiles   # no temporaries
    # run again, on an in-process cluster (a second process cluster would double the test's
    # time; the process workers' side is the worker-kill test's)
    from distributed import Client, LocalCluster
    monkeypatch.delenv("TAKIGI_TEST_HOOKS", raising=False)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as c, \
            Client(c) as client:
        fit(store, out=out, tile=8, lobes=2, quiet=True, cluster=client)
    mat = read_material(out)
    s = mat.metadata["summary"]
    assert (s["tiles_resumed"], s["tiles_fitted_this_run"]) == (len(tiles), 16 - len(tiles))
    _assert_same(mat, ref)


def test_a_store_merged_again_between_the_runs_is_not_mixed_in(store, tmp_path):
    """The interrupted fit's record holds the store's identity (its batches' resume keys): the
    store merged again from other inputs is refused before any task is sent (docs/fit.md)."""
    path = tmp_path / "s.zarr"
    shutil.copytree(store.path, path)
    with pytest.raises(KeyboardInterrupt):
        fit(open_store(path), out=tmp_path / "mat", tile=8, quiet=True, lobes=2, _stop_after_tiles=2)
    obs, var = store.read_tile(0, 32, 0, 32)
    shutil.rmtree(path)
    w = StoreWriter(path, store.light_dirs, store.view_dirs, 32, 32, dtype="float32", tile=16,
                    light_chunk=len(LD), batch_keys=lambda lc: ["the capture re-shot"])
    w.write_batch(0, np.asarray(obs) * 1.01, np.asarray(var))
    again = open_store(w.commit())
    assert again.identity != store.identity
    with pytest.raises(InputError, match="interrupted fit of another capture") as exc:
        fit(again, out=tmp_path / "mat", tile=8, quiet=True, lobes=2, cluster="local:1")
    assert "mat.partial" in str(exc.value)


def test_a_store_the_workers_cannot_read_is_an_error_not_a_hang(store, tmp_path):
    """The store moved after the client opened it: every task fails with an InputError
    that says the workers cannot read it, and the fit stops with it (Dask does not retry a
    task that raised). An in-process cluster: the tasks run on its worker threads."""
    from distributed import Client, LocalCluster
    path = tmp_path / "s.zarr"
    shutil.copytree(store.path, path)
    cap = open_store(path)
    path.rename(tmp_path / "moved.zarr")
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as c, \
            Client(c) as client:
        with pytest.raises(InputError, match="cannot read the store") as exc:
            fit(cap, out=tmp_path / "mat", tile=8, quiet=True, lobes=1, cluster=client)
    assert str(path) in str(exc.value) and "shared file system" in str(exc.value)
    assert (tmp_path / "mat.partial" / "fit_config.json").is_file()     # kept: a run that can read it resumes


def test_unreachable_scheduler_is_an_input_error(store, tmp_path, monkeypatch):
    monkeypatch.setenv("TAKIGI_CLUSTER_TIMEOUT", "2")
    address = f"tcp://127.0.0.1:{_free_port()}"      # nothing listens there
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="cannot reach a Dask scheduler") as exc:
        fit(store, out=tmp_path / "mat", tile=8, quiet=True, lobes=1, cluster=address)
    elapsed = time.perf_counter() - t0
    assert address in str(exc.value) and "--cluster" in str(exc.value)
    assert elapsed < 60.0, elapsed                    # a 2 s connect timeout, not a hang


def test_malformed_cluster_values(store, tmp_path, monkeypatch):
    for bad in ("local:0", "local:two", " "):
        with pytest.raises(InputError, match="--cluster"):
            fit(store, out=tmp_path / "mat", tile=8, quiet=True, lobes=1, cluster=bad)
    monkeypatch.setenv("TAKIGI_CLUSTER_TIMEOUT", "soon")
    with pytest.raises(InputError, match="TAKIGI_CLUSTER_TIMEOUT"):
        fit(store, out=tmp_path / "mat", tile=8, quiet=True, lobes=1, cluster="tcp://127.0.0.1:1")
    with pytest.raises(InputError, match="-o/--output"):
        fit(store, tile=8, quiet=True, lobes=1, cluster="local:1")


def test_worker_that_cannot_read_the_store_says_so(store, tmp_path):
    """What a task raises on a worker that does not see the store or the output (the
    distributed client re-raises it as is: no retry, no hang)."""
    from takigi.fit.fitlights import FitLights
    lights = FitLights.build(store.light_dirs, store.view_dirs, np.ones(len(LD), bool), "beckmann")
    settings = {"opt_g": 1.0, "opt_f": 0.0, "max_iter": 10, "lobes": 1, "error_floor": 2e-3, "noise": "given"}
    tiles_dir = tmp_path / "tiles"
    tiles_dir.mkdir()
    tiles = [(0, 8, 0, 8)]
    with pytest.raises(InputError, match="cannot read the store") as exc:
        fit_block(str(tmp_path / "elsewhere.zarr"), store.identity, tiles, 16, lights, "beckmann", settings,
                  str(tiles_dir), 1)
    assert "elsewhere.zarr" in str(exc.value) and "shared file system" in str(exc.value)
    with pytest.raises(InputError, match="cannot see the fit's output folder"):
        fit_block(str(store.path), store.identity, tiles, 16, lights, "beckmann", settings,
                  str(tmp_path / "missing"), 1)
    with pytest.raises(InputError, match="store changed since this fit started"):
        fit_block(str(store.path), "another identity", tiles, 16, lights, "beckmann", settings, str(tiles_dir), 1)
    r = fit_block(str(store.path), store.identity, tiles, 16, lights, "beckmann", settings, str(tiles_dir), 1)
    assert r["fitted"] == 1 and (tiles_dir / "0_0.npz").is_file()
    r = fit_block(str(store.path), store.identity, tiles, 16, lights, "beckmann", settings, str(tiles_dir), 1)
    assert (r["fitted"], r["skipped"]) == (0, 1)      # a rerun task keeps the tile written
