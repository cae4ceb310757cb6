"""Running a sweep: chunks, in-process or on a Dask cluster, and the labelled result."""

from __future__ import annotations

import pickle
import uuid
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _checks
from .axes import STATE, STATE_UNITS, Axis, Points, points
from .reducers import Var, normalize
from .runs import STATUS, ClosedLoopRun, OpenLoopRun, run_chunk, to_json


@dataclass(frozen=True, eq=False)
class Job:
    """What every chunk of one sweep shares (shipped once per worker): the run, the axes (with
    the grid's values; a sample's values travel with their chunk), the reducers and the sample
    spacing the batched calls record."""

    run: Any
    points: Points
    reducers: tuple[Any, ...]
    every: int | None


#: Jobs up to this size (pickled) travel inside each chunk task.
JOB_INLINE_BYTES = 256 * 1024


def _identity(x: Any) -> Any:
    return x


def sweep(
    run: OpenLoopRun | ClosedLoopRun,
    axes: Any,
    *,
    reduce: Any,
    client: Any = None,
    chunk: int = 4096,
    seed: int = 0,
    progress: bool | None = None,
    threads: int | None = None,
) -> Any:
    """Run ``run`` at every point of ``axes`` and return the reduced results as an
    ``xarray.Dataset``.

    Parameters
    ----------
    run : :class:`OpenLoopRun` or :class:`ClosedLoopRun`: what one point is.
    axes : a mapping ``{axis name: 1-D values}`` (a grid, the Cartesian product in the
        mapping's order; one dimension per axis) or :func:`sample` (random points, a ``point``
        dimension). Axis names: :mod:`fastrotor.sweep.axes`.
    reduce : a reducer or a list of them (:mod:`fastrotor.sweep.reducers`): what each point
        returns.
    client : a ``distributed.Client``: the chunks run on its cluster (Dask retries a chunk
        whose worker was lost); None (default) runs them in this process, one after another,
        with the same chunking and the same results, bit for bit.
    chunk : points per chunk (default 4096); a chunk is one batched Rust call in a worker
        (more only where the points differ in what a call shares, or their records exceed
        ``fastrotor.sweep.runs.RECORD_BUDGET``). Results do not depend on it.
    seed : seeds the one ``numpy.random.Generator`` that draws a :func:`sample`'s points, all
        up front (grids ignore it).
    progress : a progress bar (Dask's with a client, tqdm without); default: when stderr is a
        terminal.
    threads : Rust threads per chunk; default all cores in-process, and on a cluster each
        task's share of its host's cores (cores / task slots on the host).

    The dataset has the axes as coordinates (with ``units``), one variable per reduced
    quantity (``units``, ``long_name``), ``status`` (codes of ``fastrotor.sweep.STATUS``, CF
    ``flag_values`` / ``flag_meanings``), ``status_step`` (plant step, -1 when ok) and
    ``status_time`` (s, NaN when ok), and in its attributes the run's description
    (``description``; ``run``, ``axes``, ``reduce`` as JSON), ``seed`` and the fastrotor
    version. A failing point never fails the sweep: its float values are NaN and its status
    says why and when. Store it with ``ds.to_zarr(path, consolidated=False)`` (Zarr 3 warns
    that consolidated metadata is not in its specification) or ``ds.to_netcdf(path)``.
    """
    if not isinstance(run, (OpenLoopRun, ClosedLoopRun)):
        raise TypeError(f"run must be a fastrotor.sweep.OpenLoopRun or ClosedLoopRun, got {type(run).__name__}")
    chunk = _checks.integer("chunk", chunk, minimum=1)
    seed = _checks.integer("seed", seed, minimum=0)
    if threads is not None:
        threads = _checks.integer("threads", threads, minimum=1)
    if progress is None:
        import sys

        progress = bool(getattr(sys.stderr, "isatty", lambda: False)())
    progress = _checks.boolean("progress", progress)
    reducers, every = normalize(reduce, run)
    pts = points(run, axes, seed)
    n = pts.size
    bounds = [(s, min(s + chunk, n)) for s in range(0, n, chunk)]
    job = Job(run, pts if pts.grid else Points(pts.axes, {}, False), reducers, every)

    def values_of(s: int, e: int) -> dict[str, np.ndarray] | None:
        return None if pts.grid else pts.slice(s, e)

    variables = [v for r in reducers for v in r.variables(run)]
    names = [v.name for v in variables] + ["status", "status_step", "status_time"]
    full: dict[str, np.ndarray] = {}

    def store(s: int, e: int, part: dict[str, np.ndarray]) -> None:
        for k in names:
            if k not in full:
                shape = (n,) + part[k].shape[1:]
                try:
                    full[k] = np.empty(shape, dtype=part[k].dtype)
                except (MemoryError, ValueError):  # ValueError: more bytes than an array can hold
                    raise ValueError(
                        f"the results of axes' {n} points must fit in memory, got {k} of shape {shape} "
                        "(fewer points, or a reduce that keeps less)"
                    ) from None
            full[k][s:e] = part[k]

    if client is None:
        from tqdm import tqdm

        with tqdm(total=n, unit="point", desc="sweep", disable=not progress) as bar:
            for s, e in bounds:
                store(s, e, run_chunk(job, s, e, values_of(s, e), threads))
                bar.update(e - s)
    else:
        _on_cluster(client, job, bounds, values_of, threads, progress, store)
    return _dataset(run, pts, reducers, variables, full, axes, seed)


def _on_cluster(
    client: Any,
    job: Job,
    bounds: list[tuple[int, int]],
    values_of: Any,
    threads: int | None,
    progress: bool,
    store: Any,
) -> None:
    from distributed import as_completed
    from distributed import progress as dask_progress

    if threads is None:
        slots: dict[str, int] = {}
        for w in client.scheduler_info(n_workers=-1)["workers"].values():
            slots[w["host"]] = slots.get(w["host"], 0) + int(w["nthreads"])
        share: Any = slots
    else:
        share = threads
    token = uuid.uuid4().hex[:12]
    # A small job travels inside every chunk task, so that the scheduler places chunks by load
    # alone (a shared dependency would draw them to the worker holding it); a large one (long
    # held inputs) is one task whose result the chunks share; being a task result, not
    # scattered data, a lost copy is recomputed.
    if len(pickle.dumps(job, protocol=5)) <= JOB_INLINE_BYTES:
        job_f: Any = job
        extra: list[Any] = []
    else:
        job_f = client.submit(_identity, job, key=f"fastrotor-sweep-job-{token}", pure=False)
        extra = [job_f]
    # One map call: the chunks reach the scheduler in one message.
    n = len(bounds)
    futures = client.map(
        run_chunk,
        [job_f] * n,
        [s for s, _ in bounds],
        [e for _, e in bounds],
        [values_of(s, e) for s, e in bounds],
        [share] * n,
        key=[f"fastrotor-sweep-chunk-{token}-{i}" for i in range(n)],
        pure=False,
    )
    where = {f.key: b for f, b in zip(futures, bounds)}
    try:
        if progress:
            dask_progress(futures)
        for fut, part in as_completed(futures, with_results=True):
            s, e = where[fut.key]
            store(s, e, part)
            fut.release()
    finally:
        client.cancel(futures + extra)


def _axis_attrs(a: Axis, run: Any) -> dict[str, Any]:
    return {"units": a.unit, "long_name": f"sweep axis {a.name}"}


def _dataset(
    run: Any, pts: Points, reducers: Any, variables: list[Var], full: dict[str, np.ndarray], axes: Any, seed: int
) -> Any:
    import xarray as xr

    from .. import __version__

    shape = pts.shape
    if pts.grid:
        dims: tuple[str, ...] = tuple(a.name for a in pts.axes)
        coords: dict[str, Any] = {
            a.name: xr.Variable(a.name, pts.values[a.name], _axis_attrs(a, run)) for a in pts.axes
        }
    else:
        dims = ("point",)
        coords = {"point": xr.Variable("point", np.arange(shape[0]), {"long_name": "sample index"})}
        coords.update({a.name: xr.Variable("point", pts.values[a.name], _axis_attrs(a, run)) for a in pts.axes})
    data: dict[str, Any] = {}
    for v in variables:
        data[v.name] = xr.Variable(dims + v.dims, full[v.name].reshape(shape + v.shape), dict(v.attrs))
        for c, vals in v.coords.items():
            coords[c] = xr.Variable(c, vals, {"units": "s"} if c == "time" else {})
        if "state" in v.dims:
            coords["state_units"] = xr.Variable("state", np.array(STATE_UNITS, dtype=object))
        if "component" in v.dims:
            comps = list(v.coords["component"])
            coords["component_units"] = xr.Variable(
                "component", np.array([STATE_UNITS[STATE.index(c)] for c in comps], dtype=object)
            )
    data["status"] = xr.Variable(
        dims,
        full["status"].reshape(shape),
        {
            "long_name": "point status",
            "flag_values": np.arange(len(STATUS), dtype=np.int8),
            "flag_meanings": " ".join(STATUS),
        },
    )
    data["status_step"] = xr.Variable(
        dims,
        full["status_step"].reshape(shape),
        {"long_name": "plant step at which the status was decided (-1: ok)", "units": "1"},
    )
    data["status_time"] = xr.Variable(
        dims,
        full["status_time"].reshape(shape),
        {"long_name": "time at which the status was decided (NaN: ok)", "units": "s"},
    )
    size = " x ".join(str(s) for s in shape)
    kind = "grid" if pts.grid else "random sample"
    attrs: dict[str, Any] = {
        "title": "fastrotor sweep",
        "description": f"{run.description()}; {kind} of {size} points over {', '.join(a.name for a in pts.axes)}",
        "run": to_json(run.describe()),
        "axes": to_json({a.name: {"unit": a.unit} for a in pts.axes} if pts.grid else axes.to_dict()),
        "reduce": to_json([r.to_dict() for r in reducers]),
        "seed": seed,
        "fastrotor_version": __version__,
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


__all__ = ["Job", "sweep"]
