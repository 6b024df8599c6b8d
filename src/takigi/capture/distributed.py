"""The HDR merge's light batches on a Dask cluster (`takigi capture merge --cluster ...`,
docs/cluster.md).

One task per pending batch of the store (light_chunk consecutive lights: whole zarr
chunks along the light axis, so no two tasks write the same chunk file). The task merges
each light of its batch with merge.merge_stack, exactly as the one-process merge does, and
writes the batch's obs and var straight into the `<store>.partial` arrays; the client gets
back only the batch number. The manifest and the calibrated sensor (its response tables)
are one task's result that every batch depends on (takigi.cluster.share: each worker fetches
it once, and the cluster rebuilds it if the worker holding the last copy dies), and each
task checks that its worker runs the client's code (takigi.cluster.code_digest).

Only the client records a batch as done (the group's attrs, one zarr.json: several
writers would race on it), with the batch's resume key (takigi.capture.resume_keys), as
StoreWriter.write_batch does; so an interrupted run resumes at the batches not recorded,
and a batch whose inputs changed is merged again, under either kind of run.
"""

from __future__ import annotations

import os

import numpy as np

from takigi.errors import InputError


_FINISHED = [0]     # batches this worker process merged (the test hooks' count)


def merge_batch(part: str, l0: int, l1: int, shared, shape, fmax, code: str | None = None) -> int:
    """A worker's task: merge lights l0 .. l1 - 1 of the manifest and write them into the
    partial store at `part` (obs clipped to the store dtype's largest value, as the
    one-process merge). shared: (manifest, calibrated sensor); code: the client's
    takigi.cluster.code_digest(MERGE_CODE) (None: not checked). Returns l0."""
    import zarr

    from takigi.capture.merge import merge_stack
    from takigi.cluster import MERGE_CODE, check_code, test_hook

    check_code(code, MERGE_CODE)
    manifest, sensor = shared

    try:
        g = zarr.open_group(part, mode="r+")
        obs, var = g["obs"], g["var"]
    except Exception as exc:   # zarr raises several types for a folder it cannot open
        raise InputError(f"this worker (pid {os.getpid()}) cannot open the unfinished store ({type(exc).__name__}: "
                         f"{exc}); the workers need the same shared file system and paths as the client "
                         "(docs/cluster.md)", path=part) from None
    h, w = shape[:2]
    bo = np.empty((l1 - l0, h, w, 3), np.float32)
    bv = np.empty((l1 - l0, h, w, 3), np.float32)
    for i in range(l0, l1):
        r, v = merge_stack(manifest, manifest.stacks[i], sensor, shape)
        bo[i - l0] = np.minimum(r, fmax)
        bv[i - l0] = v
    obs[l0:l1] = bo
    var[l0:l1] = bv
    _FINISHED[0] += 1
    test_hook(f"{part}#{l0}", lambda: _FINISHED[0])
    return l0


def record_batch(writer, b: int) -> None:
    """Mark batch b written (by a worker) in the writer's store, with its key: the
    bookkeeping half of StoreWriter.write_batch (the merge always gives keys)."""
    from takigi.atomic import writing
    if writer.keys is None:
        raise ValueError("a distributed merge needs batch keys")
    with writing(writer.part):
        writer.record_done(b, writer.keys[b])


def merge_on_cluster(cluster, manifest, sensor, shape, writer, pending, fmax, *, quiet: bool = False) -> dict:
    """Merge the `pending` batches of `writer` (a StoreWriter) on the cluster
    (takigi.cluster.connect spec or Client), one progress bar (lights) for the job.
    Returns {"workers", "tasks"}."""
    from takigi.cluster import ENTRY, MERGE_CODE, code_digest, connect, share
    from takigi.progress import progress

    part = os.path.abspath(os.fspath(writer.part))
    with connect(cluster, quiet=quiet) as (client, _threads):
        from distributed import as_completed
        from distributed.client import FutureCancelledError
        from distributed.comm.core import CommClosedError
        from distributed.scheduler import KilledWorker

        report = {"workers": len(client.scheduler_info().get("workers", {})), "tasks": len(pending)}
        ranges = {b: writer.batch_range(b) for b in pending}
        with progress("merging on the cluster", total=sum(l1 - l0 for l0, l1 in ranges.values()),
                      quiet=quiet) as advance:
            if not pending:
                return report
            code = code_digest(MERGE_CODE)
            shared = share(client, (manifest, sensor), "merge-sensor")
            futures = {client.submit(merge_batch, part, l0, l1, shared, shape, fmax, code, pure=False): b
                       for b, (l0, l1) in ranges.items()}
            try:
                for fut in as_completed(list(futures)):
                    fut.result()
                    b = futures[fut]
                    record_batch(writer, b)
                    advance(ranges[b][1] - ranges[b][0])
            except KilledWorker as exc:
                raise InputError(f"a task's workers kept dying ({exc}); the batches finished so far are kept in "
                                 f"{part}: give the workers more memory and run again to resume",
                                 entry=ENTRY) from None
            except FutureCancelledError as exc:
                raise InputError(f"the cluster cancelled a task ({exc}); the batches finished so far are kept in "
                                 f"{part}: run again to resume", entry=ENTRY) from None
            except (OSError, CommClosedError) as exc:     # the scheduler gone
                raise InputError(f"lost the Dask scheduler ({type(exc).__name__}: {exc}); the batches finished so "
                                 f"far are kept in {part}: run the same command again to resume",
                                 entry=ENTRY) from None
            finally:
                client.cancel(list(futures))
    return report
