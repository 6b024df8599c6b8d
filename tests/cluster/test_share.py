"""takigi.cluster.share and code_digest (issue 26): the light set (the merge's sensor) that
every task needs survives the loss of the only worker holding it, where scattered data does
not (the cause of the worker-kill test's "cancelled for reason: already forgotten"); and a
worker running other code than the client is refused. An in-process cluster of two worker
threads (~1 s) per test; a worker is removed as a dead one is (unexpectedly: its data lost)."""

import os
import subprocess
import sys

import numpy as np
import pytest

from takigi.cluster import FIT_CODE, MERGE_CODE, check_code, code_digest, share
from takigi.errors import InputError


@pytest.fixture
def cluster():
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0") as c:
        yield c


def _lose_holder(client, fut):
    """Remove the worker that holds `fut`'s value as the scheduler removes a dead one."""
    (holder,) = client.who_has([fut])[fut.key]

    async def remove(dask_scheduler):
        await dask_scheduler.remove_worker(holder, stimulus_id="test-lost", expected=False, close=False)
    client.run_on_scheduler(remove)
    return holder


def _double(x):
    return x * 2


def test_a_shared_value_is_rebuilt_when_its_worker_is_lost(cluster):
    from distributed import Client, wait
    value = np.arange(5.0)
    with Client(cluster) as client:
        fut = share(client, value, "test")
        wait(fut)
        assert len(client.who_has([fut])[fut.key]) == 1
        _lose_holder(client, fut)
        got = client.submit(_double, fut, pure=False).result(timeout=120)
        np.testing.assert_array_equal(got, 2 * value)           # the value computed again elsewhere


def test_scattered_data_is_not_rebuilt(cluster):
    """The reference behaviour share() replaces: lost scattered data cannot be recovered and
    the scheduler forgets what depends on it."""
    from distributed import Client
    from distributed.client import FutureCancelledError
    with Client(cluster) as client:
        workers = sorted(client.scheduler_info()["workers"])
        fut = client.scatter(np.arange(5.0), workers=workers[-1:])
        _lose_holder(client, fut)
        with pytest.raises(FutureCancelledError):
            client.submit(_double, fut, pure=False).result(timeout=120)


def test_code_digest_is_the_same_in_another_process_and_differs_when_code_does(monkeypatch):
    import takigi.cluster as cl
    monkeypatch.setattr(cl, "_CLIENT_HERE", [True])              # the digest recomputed at each check
    here = code_digest(FIT_CODE)
    other = subprocess.run([sys.executable, "-c", "from takigi.cluster import code_digest, FIT_CODE; "
                            "print(code_digest(FIT_CODE))"], capture_output=True, text=True, check=True,
                           env={"PYTHONHASHSEED": "123", "PATH": "",                # the same takigi as here
                                **{k: os.environ[k] for k in ("PYTHONPATH",) if k in os.environ}})
    assert other.stdout.strip() == here                      # another process, another hash seed
    check_code(here, FIT_CODE)
    from takigi.fit import core
    monkeypatch.setattr(core, "MIN_VALID", core.MIN_VALID + 1)   # a constant of the chain changed
    assert code_digest(FIT_CODE) != here
    with pytest.raises(InputError, match="runs other takigi code than the client"):
        check_code(here, FIT_CODE)
    monkeypatch.undo()
    from takigi.fit import kernel
    monkeypatch.setattr(kernel, "lm_tile", lambda *a: None)      # a compiled kernel replaced
    assert code_digest(FIT_CODE) != here
    assert code_digest(MERGE_CODE) != here


def test_the_dashboard_link_is_printed_where_the_scheduler_serves_one(capsys):
    from takigi.cluster import _print_dashboard

    class Fake:
        dashboard_link = "http://head:8787/status"

        def __init__(self, services):
            self.services = services

        def scheduler_info(self):
            return {"services": self.services}

    _print_dashboard(Fake({"dashboard": 8787}), quiet=False)
    assert "cluster dashboard: http://head:8787/status" in capsys.readouterr().err
    _print_dashboard(Fake({"dashboard": 8787}), quiet=True)
    _print_dashboard(Fake({}), quiet=False)              # no bokeh on the scheduler: no dashboard
    assert capsys.readouterr().err == ""
