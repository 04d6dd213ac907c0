"""Where a batch's rises run: this machine's process pool (``local``) or a Ray cluster (``ray``).

An engine takes the jobs and calls ``on_done(index, rows, rise_wall_s)`` in the driver as each
rise finishes, in the order they finish. A job that crashes its worker is one set of error rows
("internal error: ..."), never an exception out of the engine.
"""
from __future__ import annotations

from typing import Any, Callable

from solvers.batch.jobs import RiseJob, _row, run_job, timed_run_job
from solvers.batch.results import INTERNAL_ERROR_PREFIX
from solvers.errors import InputError

ENGINES: tuple[str, ...] = ("local", "ray")
RAY_INSTALL_HINT = "--engine ray needs Ray: pip install -e '.[ray]'"

OnDone = Callable[[int, list[dict[str, Any]], float], None]


def _crash_rows(job: RiseJob, exc: BaseException) -> list[dict[str, Any]]:
    text = str(exc).strip().splitlines()
    return [_row(job.clip, job.rise, m, error=f"{INTERNAL_ERROR_PREFIX} {type(exc).__name__}: "
                 f"{text[-1] if text else ''}") for m in job.arms()]


def run_local(jobs: list[RiseJob], n_jobs: int, on_done: OnDone) -> None:
    """Over ``n_jobs`` spawned processes of this machine (in this process for one)."""
    if n_jobs <= 1 or len(jobs) <= 1:
        for k, job in enumerate(jobs):
            rows, wall_s = timed_run_job(job)
            on_done(k, rows, wall_s)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # Spawned workers: a forked placo/MuJoCo process is not safe to reuse.
    with ProcessPoolExecutor(max_workers=n_jobs, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(timed_run_job, job): k for k, job in enumerate(jobs)}
        for fut in as_completed(futures):
            k = futures[fut]
            try:
                rows, wall_s = fut.result()
            except Exception as exc:  # noqa: BLE001 - a crashed worker is one failed rise
                rows, wall_s = _crash_rows(jobs[k], exc), 0.0
            on_done(k, rows, wall_s)


def import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise InputError(RAY_INSTALL_HINT) from None
    return ray


def run_ray(jobs: list[RiseJob], n_jobs: int, on_done: OnDone, address: str | None = None) -> None:
    """One Ray task per rise. Without ``address`` a local cluster of ``n_jobs`` CPUs is started
    (and stopped after); ``auto`` or ``ray://HOST:PORT`` joins a running one, whose workers need
    this package installed. Each robot's description and model files go to the object store once
    and each worker unpacks them once (``robot_bundle``)."""
    import logging

    from solvers.batch.robot_bundle import bundle_robot, unbundle_robot
    from solvers.robot.registry import load_robot

    ray = import_ray()
    if not jobs:
        return
    owned = not ray.is_initialized()
    if owned:
        kwargs: dict[str, Any] = {"include_dashboard": False, "logging_level": logging.WARNING,
                                  "log_to_driver": False}
        if address is None:
            kwargs["num_cpus"] = n_jobs
        else:
            kwargs["address"] = address
        try:
            ray.init(**kwargs)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise InputError(f"--engine ray: cannot reach a Ray cluster at {address or 'a new local one'}: "
                             f"{exc}") from None
    try:
        bundles = {robot: ray.put(bundle_robot(load_robot(robot))) for robot in {j.robot for j in jobs}}

        @ray.remote(num_cpus=1, max_retries=1)
        def rise_task(bundle: Any, job: RiseJob) -> tuple[list[dict[str, Any]], float]:
            return timed_run_job(job, unbundle_robot(bundle))

        pending = {rise_task.remote(bundles[job.robot], job): k for k, job in enumerate(jobs)}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                k = pending.pop(ref)
                try:
                    rows, wall_s = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - a failed task or lost worker: that rise
                    rows, wall_s = _crash_rows(jobs[k], exc), 0.0
                on_done(k, rows, wall_s)
    finally:
        if owned:
            ray.shutdown()


def run_engine(engine: str, jobs: list[RiseJob], n_jobs: int, on_done: OnDone,
               address: str | None = None) -> None:
    if engine == "local":
        if address is not None:
            raise InputError("--address is for --engine ray")
        run_local(jobs, n_jobs, on_done)
    elif engine == "ray":
        run_ray(jobs, n_jobs, on_done, address)
    else:
        raise InputError(f"unknown engine {engine!r}; choose from {', '.join(ENGINES)}")


def run_batch(jobs: list[RiseJob], n_jobs: int = 1,
              progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Run the jobs over ``n_jobs`` local processes; rows come back in job order."""
    results: list[list[dict[str, Any]]] = [[] for _ in jobs]
    done = 0

    def keep(k: int, rows: list[dict[str, Any]], _wall_s: float) -> None:
        nonlocal done
        results[k], done = rows, done + 1
        if progress is not None:
            progress(done, len(jobs))

    run_local(jobs, n_jobs, keep)
    return [row for rows in results for row in rows]


__all__ = ["ENGINES", "RAY_INSTALL_HINT", "import_ray", "run_batch", "run_engine", "run_local", "run_ray",
           "run_job"]
