"""Scale-out on Ray: an evaluation's trials on a pool of actors, and a data set's shards as tasks, on this
machine or across a cluster.

Ray is an optional extra (``pip install -e '.[cluster]'``); nothing imports it unless ``--ray`` is given.
Each actor loads the networks and checks the trees once, as a process pool's worker initialiser does
(``executive.evaluation._init_worker``), then runs trials one at a time: a trial is a pure function of its
spec, so an actor on another machine gives the result a local process would. Results come back to the
driver as they finish, so the driver's journal and progress bar see them in the same callback as a
process pool's. An actor that dies (its process killed, its node lost) is restarted by Ray, on another
node if need be, and the trial it was running runs again there. A data generator's shards are tasks
that write into one folder (shared by every node), each rerun from what is on disk if its worker dies.
"""
from __future__ import annotations

import os
from contextlib import contextmanager

from executive.errors import UserError

INSTALL_HINT = "pip install -e '.[cluster]'"
LOCAL, RUNNING = "local", "auto"  # start a cluster in this process; connect to the one RAY_ADDRESS or `ray start` names
ACTOR_RESTARTS = 3  # per actor: a node lost now and then must not end an evaluation of hours
TRIAL_RETRIES = 3  # per trial, on a restarted actor


def import_ray():
    """Ray, or the one line that says how to install it (exit 2 through the CLI's UserError path)."""
    try:
        import ray
    except ImportError:
        raise UserError(f"--ray needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


@contextmanager
def connected(address: str, cpus: int | None = None):
    """Ray connected to ``address`` (``local``, ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT``) for the block.

    ``cpus`` sizes a local cluster only; a running cluster has the CPUs its ``ray start`` gave it.
    """
    # Ray reads these when it starts its processes: the project never reaches the network on its own.
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    ray = import_ray()
    options = {"num_cpus": cpus, "include_dashboard": False} if address == LOCAL else {}
    try:
        # Workers' output would break the progress bar's line; it stays in the session's log folder.
        ray.init(address=address, log_to_driver=False, **options)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        raise UserError(f"--ray {address}: cannot connect ({' '.join(str(exc).split())[:200]})") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def cluster_cpus(ray) -> int:
    """The CPUs of the cluster Ray is connected to: one actor or shard task each."""
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


class TrialWorker:
    """A Ray actor's body: the networks and trees loaded once, then one trial per call."""

    def __init__(self, *init_args):
        from executive.evaluation import _init_worker

        _init_worker(*init_args)

    def run(self, spec):
        from executive.evaluation import run_trial

        return run_trial(spec)


def run_on_actors(ray, specs, actors: int | None, init_args, on_result) -> None:
    """Run ``specs`` on ``actors`` actors (at most, and by default, one per CPU of the cluster), ``on_result`` as
    each finishes.

    Trials go to the actors one at a time, so a fast actor takes more of them and every CPU stays busy to
    the end. An actor that stays dead after its restarts gives its trial back to the others.
    """
    worker = ray.remote(num_cpus=1, max_restarts=ACTOR_RESTARTS, max_task_retries=TRIAL_RETRIES)(TrialWorker)
    # No more actors than the cluster has CPUs: a trial handed to an actor that never gets a CPU would wait forever.
    cpus = cluster_cpus(ray)
    count = min(len(specs), actors or cpus, cpus)
    todo = list(reversed(specs))
    running: dict = {}  # the trial's ObjectRef: (its actor, its spec)

    def hand_out(actor) -> None:
        if todo:
            spec = todo.pop()
            running[actor.run.remote(spec)] = (actor, spec)

    for _ in range(count):
        hand_out(worker.remote(*init_args))
    while running:
        (ready,), _ = ray.wait(list(running), num_returns=1)
        actor, spec = running.pop(ready)
        try:
            result = ray.get(ready)
        except ray.exceptions.RayActorError:
            todo.append(spec)
            if not running:
                raise UserError(f"every Ray worker died; {len(todo)} trial(s) not run: run again with --resume") from None
            continue
        on_result(result)
        hand_out(actor)


def run_shards(ray, generate, shards: int, on_done, *args) -> None:
    """``generate(*args, shard=(i, shards))`` for every shard as a Ray task, ``on_done(count)`` as each ends.

    The generators keep what is on disk and write the same files in any split, so a retried shard (its
    worker died) and the single merging pass that follows, as after ``--shard`` runs, redo nothing.
    """
    task = ray.remote(num_cpus=1, max_retries=TRIAL_RETRIES)(generate)
    running = [task.remote(*args, shard=(i, shards)) for i in range(shards)]
    while running:
        ready, running = ray.wait(running, num_returns=1)
        ray.get(ready)
        on_done(shards - len(running))


def render_shards(address: str, generate, *args, make_progress=None, most: int | None = None) -> None:
    """``generate(*args, shard=(i, n))`` as Ray tasks on the cluster at ``address``, one shard per CPU (at most
    ``most``); ``make_progress(n)`` gives the callback told how many shards are done (default: a line each).
    The caller's unsharded pass then finds every image on disk and merges them, as after ``--shard`` runs."""
    with connected(address) as ray:
        shards = min(cluster_cpus(ray), most or cluster_cpus(ray))
        on_done = make_progress(shards) if make_progress else lambda done: print(f"shards done: {done}/{shards}")
        run_shards(ray, generate, shards, on_done, *args)
