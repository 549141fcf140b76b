"""The Ray executor on a simulated two-node cluster: what each cell reserves is what it uses."""

from __future__ import annotations

import os
import signal
import sys
from types import SimpleNamespace
from typing import Any

import pytest

from vsbench import plugins
from vsbench.api import UsageError

ray = pytest.importorskip("ray")
from ray.cluster_utils import Cluster  # noqa: E402

# Ray's workers cannot import this test module: send its functions (the stand-in cell) whole.
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

# Many clusters export a thread count for the whole node, which Ray then leaves as it is: with it
# a cell's torch would take every core of the node (torch caps the count at the cores).
NODE_THREADS = "8"


@pytest.fixture(scope="module")
def cluster() -> Any:
    """Two nodes of 2 CPUs and 1 declared GPU each (Ray schedules on declared GPUs alone)."""
    saved = os.environ.get("OMP_NUM_THREADS")
    # ray.init installs a SIGTERM handler that exits the process: later tests need the default.
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    os.environ["OMP_NUM_THREADS"] = NODE_THREADS  # the nodes' processes inherit it
    nodes = Cluster(initialize_head=True, head_node_args={"num_cpus": 2, "num_gpus": 1})
    try:
        nodes.add_node(num_cpus=2, num_gpus=1)
        nodes.wait_for_nodes()
        # One driver for every test: each executor run then reuses the workers (and their
        # imported torch) instead of starting and shutting down its own connection.
        ray.init(address=nodes.address, include_dashboard=False, log_to_driver=False)
        yield nodes
    finally:
        ray.shutdown()
        nodes.shutdown()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        if saved is None:
            os.environ.pop("OMP_NUM_THREADS", None)
        else:
            os.environ["OMP_NUM_THREADS"] = saved


def cells(n: int) -> list[SimpleNamespace]:
    # The executor names a cell by its label, as it does a PreparedCell.
    return [SimpleNamespace(cell=SimpleNamespace(id=f"c{i}"), label=f"c{i}") for i in range(n)]


def record_where_and_when(cell: Any, report: Any) -> dict[str, Any]:
    """A stand-in for a cell: where it ran, when, and with what it was given."""
    import time

    import ray
    import torch

    started = time.monotonic()
    time.sleep(1.0)
    return {
        "node": ray.get_runtime_context().get_node_id(),
        "started": started,
        "ended": time.monotonic(),
        "threads": torch.get_num_threads(),
        "gpus": ray.get_gpu_ids(),
        "cuda_visible": os.environ.get("CUDA_VISIBLE_DEVICES"),
    }


def run(executor: Any, n: int) -> dict[str, dict[str, Any]]:
    stages: list[tuple[str, str]] = []
    done = executor.run(cells(n), record_where_and_when, lambda *s: stages.append(s))
    return {cell.cell.id: result for cell, result in done}


def ray_executor(**options: Any) -> Any:
    return plugins.get("executor", "ray").obj(**options)


def test_cells_take_a_gpu_each_by_default_so_a_node_runs_one_at_a_time(cluster) -> None:
    results = run(ray_executor(), 4)
    assert len(results) == 4
    by_node: dict[str, list[dict[str, Any]]] = {}
    for result in results.values():
        by_node.setdefault(result["node"], []).append(result)
    assert len(by_node) == 2, "the cells did not use both nodes"
    for node, ran in by_node.items():
        ran.sort(key=lambda r: r["started"])
        for before, after in zip(ran, ran[1:], strict=False):
            # time.monotonic is one clock for every process of a machine (all nodes are here).
            assert after["started"] >= before["ended"], f"two cells at once on node {node}"
    assert all(len(r["gpus"]) == 1 for r in results.values())
    # The reservation, not the node's OMP_NUM_THREADS, sets the training's thread count.
    assert {r["threads"] for r in results.values()} == {1}


def test_cpus_per_cell_is_the_reservation_and_the_thread_count(cluster) -> None:
    results = run(ray_executor(cpus_per_cell=2, gpus_per_cell=0), 2)
    assert {r["threads"] for r in results.values()} == {2}
    # Two cells of 2 CPUs cannot share a 2-CPU node.
    assert len({r["node"] for r in results.values()}) == 2
    # A cell that reserved no GPU sees none, rather than training on another cell's.
    assert all(r["gpus"] == [] and r["cuda_visible"] == "" for r in results.values())


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        ({"gpus_per_cell": 1, "cpus_per_cell": 3}, "has the 3 CPU + 1 GPU that a cell reserves"),
        ({"gpus_per_cell": 0.5, "cpus_per_cell": 4}, "(--cpus-per-cell 4, --gpus-per-cell 0.5)"),
    ],
)
def test_a_reservation_no_node_can_hold_is_a_one_line_error(cluster, options, expected) -> None:
    with pytest.raises(UsageError) as error:
        run(ray_executor(**options), 1)
    message = str(error.value)
    assert expected in message and "\n" not in message
    assert "its nodes: 2 × (2 CPU + 1 GPU)" in message


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        ({"cpus_per_cell": 0}, "--cpus-per-cell must be a whole number of CPUs, 1 or more"),
        ({"cpus_per_cell": 1.5}, "--cpus-per-cell must be a whole number of CPUs, 1 or more"),
        ({"gpus_per_cell": 2}, "--gpus-per-cell must be 0, 1 or a fraction between them"),
        ({"gpus_per_cell": -0.5}, "--gpus-per-cell must be 0, 1 or a fraction between them"),
    ],
)
def test_bad_reservations_are_refused_before_ray_starts(options, expected) -> None:
    with pytest.raises(UsageError, match=expected):
        ray_executor(**options)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--executor", "ray", "--gpus-per-cell", "2"], "--gpus-per-cell must be 0, 1 or a"),
        (["--executor", "ray", "--cpus-per-cell", "0"], "--cpus-per-cell must be a whole number"),
        (["--cpus-per-cell", "2"], "--cpus-per-cell and --gpus-per-cell are for --executor ray"),
    ],
)
def test_the_command_line_refuses_them_in_one_line_before_any_work(args, expected, capsys):
    from vsbench.cli import main

    assert main(["suite", "run", "smoke", "--profile", "smoke", *args]) == 2
    error = capsys.readouterr().err
    assert expected in error and error.strip().count("\n") == 0
