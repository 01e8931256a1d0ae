"""Speed-up of `executive eval --ray` on a simulated cluster on loopback: N nodes of one CPU each.

``ray.cluster_utils.Cluster`` starts a head and N - 1 more nodes on this machine, each with its own raylet
and one CPU, as ``ray start`` on N machines would; the evaluation then runs against the head's address.
Run it for 1 and for 2 nodes and compare the wall times (docs/cluster.md):

    .venv/bin/python benchmarks/ray_loopback_nodes.py --nodes 1 --out /tmp/ray1
    .venv/bin/python benchmarks/ray_loopback_nodes.py --nodes 2 --out /tmp/ray2
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, default=2)
    parser.add_argument("--out", required=True, help="the evaluation's output folder")
    args = parser.parse_args(argv)
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"  # as executive.cluster does: nothing reaches the network
    from ray.cluster_utils import Cluster

    from executive.cli import main as executive

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    for _ in range(args.nodes - 1):
        cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    try:
        started = time.time()
        code = executive(["eval", "--scenes", "single", "--modes", "click", "--trials", "1", "--only-corrected",
                          "--ray", cluster.address, "--out", args.out])
        print(json.dumps({"nodes": args.nodes, "rc": code, "wall_s": round(time.time() - started, 1)}))
    finally:
        cluster.shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
