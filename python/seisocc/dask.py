"""A store's plan of tasks run on a ``dask.distributed`` cluster, then finalized.

``run(store, client)`` maps ``seisocc task run STORE --task I`` over the tasks that have no
record yet (each one a process on a worker, with its own thread count and memory budget),
with Dask's retries for workers that die, then runs ``seisocc task finalize``. Rerunning it
after a crash runs only the tasks without a record; a rerun task writes the same bytes, and
finalize merges the records exactly, so the store is the one a single process writes.

``store`` is a path or a URL (``s3://bucket/prefix/x.zarr``; the workers need the same AWS
settings, e.g. ``AWS_ENDPOINT_URL``, in their environment).
"""
import os

from ._binary import call


def is_url(store):
    return "://" in str(store)


def plan_of(store):
    """The store's plan (``seisocc_tasks/plan.json``) as ``seisocc task status`` reports it:
    ``{"plan": id, "stage", "tasks", "task_columns", "done", "missing"}``."""
    return call("task", "status", store)


def missing(store):
    """The tasks of the store's plan that have no record yet."""
    return plan_of(store)["missing"]


def _run_task(store, task, threads, memory):
    return call("task", "run", store, "--task", task, "--threads", threads, "--memory", memory)


def run(store, client, retries=3, threads=1, memory="1GiB", finalize=True):
    """Runs every task of ``store``'s plan that has no record on ``client``'s workers, then
    (``finalize``) finalizes the store; returns ``{"tasks": N, "ran": [indices], "summaries":
    [each task's], "finalized": summary or None}``. ``threads`` and ``memory`` are each task's (``--threads``,
    ``--memory``); ``retries``: how often Dask reruns a task whose worker died."""
    store = store if is_url(store) else os.path.abspath(store)
    plan = plan_of(store)
    todo = plan["missing"]
    futures = client.map(
        _run_task,
        [store] * len(todo),
        todo,
        [threads] * len(todo),
        [memory] * len(todo),
        key=[f"seisocc-task-{plan['plan']}-{i}" for i in todo],
        retries=retries,
        pure=False,
    )
    results = client.gather(futures)
    ran = sorted(r["task"] for r in results if r.get("ran"))
    summary = call("task", "finalize", store) if finalize else None
    return {"tasks": plan["tasks"], "ran": ran, "summaries": results, "finalized": summary}
