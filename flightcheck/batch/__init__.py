"""Batch experiments: a grid of seeded runs on local processes or a Dask cluster, kept in a crash-safe JSONL file.

A *run* is one planner run of one algorithm on one scenario under one protocol, taken as far
as the batch's stage (plan, smooth, or fly under one or more wind samples). Its key is
``(scenario, algorithm, run, protocol, wind sample)`` and its seeds come from that key alone
(:mod:`flightcheck.seeds`), so a run gives the same result whichever worker runs it, in
whatever order, with one process, several, or a Dask cluster.

The package, one concept a module: :mod:`~flightcheck.batch.grid` (Settings and tasks),
:mod:`~flightcheck.batch.records` (RunRecord, FunctionRecord), :mod:`~flightcheck.batch.runner`
(the body of one run, through :mod:`flightcheck.stages`), :mod:`~flightcheck.batch.store`
(``results.jsonl`` and the manifest), :mod:`~flightcheck.batch.executor` (one loop over any
``concurrent.futures.Executor``) and :mod:`~flightcheck.batch.run` (the two batch drivers).
"""

from flightcheck.batch.executor import default_workers, run_tasks
from flightcheck.batch.grid import (EQUAL_BUDGET, PAPER_ALGORITHMS, PAPER_CASES, PROTOCOLS, STAGES, FunctionTask,
                                    PathTask, Settings, function_grid, path_grid)
from flightcheck.batch.records import (MEASURED_FIELDS, RECORD_FORMAT, FunctionRecord, RunRecord, record_from_dict,
                                       upgraded)
from flightcheck.batch.run import BatchOutcome, run_batch, run_function_batch
from flightcheck.batch.runner import HISTORY_POINTS, subsample
from flightcheck.batch.store import MANIFEST_FILE, RESULTS_FILE, ResultStore
from flightcheck.seeds import run_seed, stable_hash, wind_seeds

__all__ = [
    "BatchOutcome", "EQUAL_BUDGET", "FunctionRecord", "FunctionTask", "HISTORY_POINTS", "MANIFEST_FILE",
    "MEASURED_FIELDS", "PAPER_ALGORITHMS", "PAPER_CASES", "PROTOCOLS", "PathTask", "RECORD_FORMAT", "RESULTS_FILE",
    "ResultStore", "RunRecord", "STAGES", "Settings", "comparable", "default_workers", "function_grid", "path_grid",
    "record_from_dict", "run_batch", "run_function_batch", "run_seed", "run_tasks", "stable_hash", "subsample",
    "wind_seeds",
]


def comparable(record) -> dict:
    """``record`` (a RunRecord, FunctionRecord or its dict) without the fields that measure the machine."""
    if isinstance(record, dict):
        return {k: v for k, v in upgraded(record).items() if k not in MEASURED_FIELDS and k != "format"}
    return {k: v for k, v in record.comparable().items() if k != "format"}
