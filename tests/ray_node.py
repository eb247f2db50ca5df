"""A Ray worker node joining a head on 127.0.0.1, for tests of a cluster on one machine.

``ray start --address`` refuses to join a head that keeps to loopback (a single-machine Ray,
``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``), and with that variable at 1 it swaps 127.0.0.1 for the
machine's network address. This takes the steps ``ray start --address`` takes after that refusal:
a raylet for this node on 127.0.0.1, registered with the head's GCS, until the process is killed.
Token authentication comes from the environment, as for ``ray start`` (``RAY_AUTH_MODE``,
``RAY_AUTH_TOKEN_PATH``).

    python tests/ray_node.py 127.0.0.1:PORT CPUS TEMP_DIR
"""

import sys
import time

from ray._private.node import Node
from ray._private.parameter import RayParams

if __name__ == "__main__":
    address, cpus, temp_dir = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    params = RayParams(gcs_address=address, node_ip_address="127.0.0.1", num_cpus=cpus, temp_dir=temp_dir)
    node = Node(params, head=False, shutdown_at_exit=True, spawn_reaper=True)
    print(f"joined {address} as node {node.node_id}", flush=True)
    while True:
        time.sleep(3600)
