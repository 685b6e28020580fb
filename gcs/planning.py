"""Where a live agent's planner runs, so that no plan delays the setpoint stream.

``gcs run`` streams every vehicle's setpoints and reads its MAVLink from one event loop.
A plan can take hundreds of milliseconds (a first sweep plan on a big map) and a
planner may hold the GIL throughout, so plans run in worker processes:

* a :class:`PlannerPool` owns ``W`` worker processes, forked from a fork server that
  imported the planners before the ground opened any socket or thread, and niced
  (``WORKER_NICE``) so the event loop and the simulators win the CPU from them;
* each agent is pinned to one worker (round robin), which keeps the agent's planner and
  a replica of its belief between plans, so a request carries only what changed: the
  belief rectangles changed since the last request (:meth:`Belief.take_patch`), the
  peer positions and the vehicle state;
* the agent flies its current trajectory until the new plan arrives, and flies that
  only if it still starts near the vehicle (``gcs.agent``: a plan that took so long that
  the vehicle has moved on is dropped and made again).

:class:`ThreadPlanning` runs the plan on a thread of the agent's own process instead
(``run.planner_workers = 0``): not isolated, kept for comparison and for agents built
without a pool.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import os
import select
import signal
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from gcs.clock import perf_timer
from gcs.planner.base import Plan, VehicleState
from gcs.searcher import Searcher

#: niceness of the planner workers (the event loop and the simulators run at 0)
WORKER_NICE = 10
#: modules the fork server imports once, so each worker starts with them loaded
PRELOAD = ("gcs.planning", "gcs.planner.registry", "gcs.planner.paper",
           "gcs.planner.baselines")


class PlannerWorkerDied(RuntimeError):
    """A planner worker process ended while it held an agent's planner."""


class ThreadPlanning:
    """Plans on a thread of the agent's process (no isolation from the GIL)."""

    #: the planner reads the agent's own belief while it plans
    shares_belief = True

    async def plan(self, searcher: Searcher, now_s: float,
                   state: VehicleState) -> tuple[Plan, float | None]:
        """A plan from the state at ``now_s`` and its compute time (not yet flown)."""
        return await asyncio.to_thread(searcher.compute, now_s, state)


class _Worker:
    """One worker process (a single-process executor) and the agents pinned to it."""

    def __init__(self, ctx, nice: int) -> None:
        self.executor = ProcessPoolExecutor(max_workers=1, mp_context=ctx,
                                            initializer=_worker_init,
                                            initargs=(nice, os.getpid()))
        self.pid: int | None = None
        self.started = self.executor.submit(os.getpid)


class RemotePlanning:
    """One agent's planner, installed on a pool worker at the first plan."""

    #: the planner reads its replica: the agent's belief may change while it plans
    shares_belief = False

    def __init__(self, worker: _Worker, key: int) -> None:
        self._worker, self._key = worker, key
        self._installed = False

    async def plan(self, searcher: Searcher, now_s: float,
                   state: VehicleState) -> tuple[Plan, float | None]:
        """A plan from the state at ``now_s`` and its compute time (not yet flown)."""
        belief = searcher.belief
        if self._installed:
            install, patch = None, belief.take_patch()
        else:  # the replica starts as a copy of the belief as it is now
            belief.take_dirty()
            install, patch = (searcher.planner, belief), None
            self._installed = True
        peers = searcher.peer_positions(now_s)
        loop = asyncio.get_running_loop()
        try:
            return await loop.run_in_executor(
                self._worker.executor, _worker_step, self._key, install, patch, now_s, state,
                peers)
        except BrokenProcessPool:
            raise PlannerWorkerDied(f"the planner worker (pid {self._worker.pid}) "
                                    "ended") from None


class PlannerPool:
    """``workers`` planner processes shared by a mission's agents (see the module)."""

    def __init__(self, workers: int, *, nice: int = WORKER_NICE) -> None:
        if workers < 1:
            raise ValueError(f"a planner pool needs at least one worker, got {workers}")
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(list(PRELOAD))
        self._workers = [_Worker(ctx, nice) for _ in range(workers)]
        self._next = 0

    def planning_for(self, key: int) -> RemotePlanning:
        """The planning of agent ``key`` (a vehicle id), pinned to the next worker."""
        worker = self._workers[self._next % len(self._workers)]
        self._next += 1
        return RemotePlanning(worker, key)

    async def started(self) -> list[int]:
        """Wait until every worker runs; their PIDs."""
        for w in self._workers:
            w.pid = await asyncio.wrap_future(w.started)
        return self.pids

    @property
    def pids(self) -> list[int]:
        return [w.pid for w in self._workers if w.pid is not None]

    def close(self) -> None:
        """End every worker, a plan in progress included, and reap it."""
        for w in self._workers:
            if w.pid is None and w.started.done() and w.started.exception() is None:
                w.pid = w.started.result()
            if w.pid is not None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(w.pid, signal.SIGTERM)
        for w in self._workers:
            w.executor.shutdown(wait=True, cancel_futures=True)


def default_workers(n_agents: int) -> int:
    """One worker per agent, at most one per core."""
    return max(1, min(n_agents, os.cpu_count() or 1))


# ----- in the worker process --------------------------------------------------------
_SLOTS: dict[int, tuple] = {}


def _worker_init(nice: int, ground_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the ground ends the workers itself
    with contextlib.suppress(OSError):
        os.nice(nice)
    threading.Thread(target=_outlive_not, args=(ground_pid,), daemon=True).start()


def _outlive_not(ground_pid: int) -> None:
    """End this worker, and the fork server it came from, once the ground process is
    gone (killed with SIGKILL, it could not end them itself): waits on a pidfd of the
    ground (Linux), which becomes readable when that process exits."""
    try:
        select.select([os.pidfd_open(ground_pid)], [], [])
    except ProcessLookupError:  # already gone
        pass
    except (AttributeError, OSError):  # no pidfd on this system: no watch
        return
    with contextlib.suppress(OSError):
        os.kill(os.getppid(), signal.SIGTERM)
    os._exit(0)


def _worker_step(key: int, install, patch, now_s: float, state: VehicleState, peers):
    if install is not None:
        _SLOTS[key] = install
    planner, belief = _SLOTS[key]
    if patch is not None:
        belief.apply_patch(patch)
    t0 = perf_timer()
    plan = planner.step(now_s, state, peers, belief)
    return plan, perf_timer() - t0
