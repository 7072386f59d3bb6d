"""A drop study in 4 shards on a local Dask cluster merges to the single run.

Dask rather than Ray: dask.distributed is a pure-Python wheel (Ray ships a
large native wheel per platform and starts its own object store), its
LocalCluster starts in seconds on 2 cores, and the same client code talks to
a scheduler on a real cluster (dask-jobqueue for Slurm/PBS, dask-kubernetes).
"""

import subprocess

import pytest

import recede

from dask import distributed

DETERMINISTIC = ["wind", "look_ahead", "lidar", "bias_std", "noise_std", "drops", "mean_miss", "median_miss", "max_miss"]


def strip(rows):
    return [{k: r[k] for k in DETERMINISTIC} for r in rows]


def test_four_shards_on_a_local_dask_cluster_equal_the_single_run(small_study, tmp_path):
    single = recede.drop_study(small_study, out=tmp_path / "single")
    assert sum(r["drops"] for r in single) == recede.study_size(small_study) == 32
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            merged = recede.drop_study_dask(client, small_study, shards=4, out=tmp_path / "merged")
    # Miss statistics are equal exactly (same cases, same seeds, sums in
    # case order); the compute columns are wall-clock measurements.
    assert strip(merged) == strip(single)
    drops = lambda d: [
        line.split(",")[:17] + line.split(",")[20:]
        for line in (d / "drops.csv").read_text().splitlines()
    ]
    assert drops(tmp_path / "merged") == drops(tmp_path / "single")


def test_shards_from_python_merge_like_the_cli(small_study, tmp_path, recede_bin):
    """Shards made by Python and by `recede drop --shard` are the same
    format: the CLI merges Python's shards into the single run's summary."""
    shard_dir = tmp_path / "shards"
    shard_dir.mkdir()
    for i in (1, 2, 3):
        (shard_dir / f"shard-{i}-of-3.json").write_text(recede.drop_shard(small_study, i, 3))
    subprocess.run(
        [str(recede_bin), "drop", "merge", str(shard_dir), "--out", str(tmp_path / "cli")],
        check=True,
        capture_output=True,
    )
    single = recede.drop_study(small_study)
    import csv

    with open(tmp_path / "cli" / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["drops"]) for r in rows] == [r["drops"] for r in single]
    assert [r["mean_miss_ft"] for r in rows] == [f"{r['mean_miss']:.2f}" for r in single]
