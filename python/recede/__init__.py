"""recede from Python: Model Predictive Control implemented in Rust.

Models (``Model.pendulum()``, ``Model.helicopter()``, ``Model.parafoil()``,
``Model.ode(...)``, ``Model.state_space(...)``, ``Model.python(f, nx, nu)``),
``LinearModel`` (continuous or discrete matrices), ``LinearMpc`` and
``NonlinearMpc`` (settings as keyword arguments), ``simulate`` (closed
loops), analysis (``poles``, ``dlqr``, ``lqr``, ``margins``), scenario files
(``run_scenario``, ``check_scenario``), parafoil drop studies
(``drop_study``, ``drop_shard``, ``merge_shards``, ``drop_study_dask``) and
the thesis reproduction (``reproduce``).

Arrays are numpy arrays (anything ``numpy.asarray`` takes is accepted).
Errors of the library raise :class:`RecedeError` (a ``ValueError``) with the
library's message. Long work runs with the GIL released, so Python threads
(and Dask's threaded workers) run in parallel with it.
"""

from ._native import (
    LinearModel,
    LinearMpc,
    Model,
    NonlinearMpc,
    RecedeError,
    check_scenario,
    dlqr,
    drop_shard,
    drop_study,
    experiment_ids,
    lqr,
    margins,
    merge_shards,
    poles,
    reproduce,
    run_scenario,
    simulate,
    study_size,
    time_control,
)

__all__ = [
    "LinearModel",
    "LinearMpc",
    "Model",
    "NonlinearMpc",
    "RecedeError",
    "check_scenario",
    "dlqr",
    "drop_shard",
    "drop_study",
    "drop_study_dask",
    "experiment_ids",
    "lqr",
    "margins",
    "merge_shards",
    "poles",
    "reproduce",
    "run_scenario",
    "simulate",
    "study_size",
    "time_control",
]


def drop_study_dask(client, path, shards, out=None, base=None, threads=None):
    """Runs a drop study on a Dask cluster in ``shards`` shards and merges them.

    Each shard is one task, ``drop_shard(path, i, shards, threads)``, which
    returns the shard's JSON text: workers need the study file (and its wind
    files) at ``path`` but no shared output directory. The merged summary is
    the one ``drop_study(path)`` gives (same cases, same seeds), compute
    times aside, which are measured.

    ``client`` is a ``dask.distributed.Client`` (e.g. of a ``LocalCluster``,
    or of a scheduler on a real cluster). Returns the summary rows; with
    ``out``, the merged outputs (drops.csv, summary.csv, figures) are
    written there.
    """
    import os

    path = os.path.abspath(os.fspath(path))
    futures = [
        client.submit(drop_shard, path, i, shards, threads, pure=False)
        for i in range(1, shards + 1)
    ]
    texts = client.gather(futures)
    return merge_shards(texts, out=out, base=base)
