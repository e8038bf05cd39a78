"""The local backends of a run: scenes in this process, or in a pool of spawned worker
processes. Both (and :func:`simmees.generation.run.ray_cluster.run_on_ray`) take the scene ids
to do and call ``finished(scene_id, entry, error)`` in this process as each scene ends."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from simmees.assets.library import ObjectLibrary
from simmees.config import Config
from simmees.generation.run import worker
from simmees.generation.run.errors import check_disk_full
from simmees.generation.run.folder import remove_dead_temp_files

__all__ = ["Finished", "TrialProgress", "run_in_process", "run_on_pool"]

#: ``finished(scene_id, manifest entry or None, one-line error or None)``
Finished = Callable[[int, "dict | None", "str | None"], None]


#: ``on_trial()`` and ``on_plan(trials)`` of one scene (see ``process_scene``)
Callbacks = tuple["Callable[[], None] | None", "Callable[[int], None] | None"]


@contextlib.contextmanager
def _trial_bar(progress: bool, scene_id: int) -> Iterator[Callbacks]:
    """A tqdm bar of the dynamics trials within one scene (``position=1``, ``leave=False``),
    for scenes run in this process; its total (hence the rate and ETA) is set once the
    analytic stage knows how many trials the scene runs. Yields (on_trial, on_plan)."""
    if not progress:
        yield None, None
        return
    from tqdm import tqdm

    with tqdm(desc=f"scene {scene_id} trials", unit="trial", position=1, leave=False) as bar:
        def plan(n: int) -> None:
            bar.reset(total=n)

        yield (lambda: bar.update(1)), plan


def run_in_process(todo: Sequence[int], scene_dir: str, finished: Finished, config: Config,
                   library: ObjectLibrary, progress: bool = True) -> None:
    """Scenes ``todo`` one after the other in this process, with the library already loaded;
    one bad scene fails alone; a full disk stops the run (:class:`DiskFullError`)."""
    with worker.in_this_process(config, library):
        for sid in todo:
            try:
                with _trial_bar(progress, sid) as (on_trial, on_plan):
                    entry = worker.run_scene_job(sid, scene_dir, on_trial, on_plan)
            except Exception as exc:  # one bad scene must not end the run; a full disk does
                check_disk_full(exc, sid, scene_dir)
                finished(sid, None, f"{type(exc).__name__}: {exc}")
            else:
                finished(sid, entry, None)


class TrialProgress:
    """The run's trials across pool workers: a thread in the driver reads the workers'
    ``("plan", scene, n)`` / ``("trials", scene, k)`` messages (:func:`worker.init_worker`)
    and keeps a tqdm bar of trials done out of the trials planned so far (scenes still in
    their frames or analytic stage add theirs when they get there), with the rate and ETA."""

    def __init__(self, queue: Any, scenes: int, enabled: bool = True) -> None:
        from tqdm import tqdm

        self.queue, self.scenes = queue, scenes
        self.planned: dict[int, int] = {}
        self.done: dict[int, int] = {}
        self.bar = tqdm(total=0, desc="trials", unit="trial", position=1, disable=not enabled,
                        dynamic_ncols=True)
        self._thread = threading.Thread(target=self._run, name="trial-progress", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            try:
                msg = self.queue.get()
            except (EOFError, OSError):  # the manager is gone (Ctrl-C reaches it too)
                return
            if msg is None:
                return
            kind, sid, n = msg
            if kind == "plan":
                self.planned[sid] = n
                self.bar.total = sum(self.planned.values())
                self.bar.set_postfix_str(f"{len(self.planned)}/{self.scenes} scenes planned",
                                         refresh=False)
                self.bar.refresh()
            else:
                self.done[sid] = self.done.get(sid, 0) + n
                self.bar.update(n)

    def close(self) -> None:
        try:
            self.queue.put(None)
        except (EOFError, OSError):  # the manager is gone: so is the reading thread's queue
            pass
        self._thread.join(timeout=10)
        self.bar.close()


def run_on_pool(todo: Sequence[int], init_args: tuple, scene_dir: str, finished: Finished,
                workers: int, progress: bool = True) -> None:
    """Scenes ``todo`` on ``workers`` spawned processes (one thread each), each set up once by
    :func:`~simmees.generation.run.worker.init_worker` with ``init_args``; with ``progress`` a
    bar of the trials of all workers (:class:`TrialProgress`)."""
    ctx = mp.get_context("spawn")
    with contextlib.ExitStack() as stack:
        trials = None
        if progress:
            manager = stack.enter_context(ctx.Manager())
            trials = TrialProgress(manager.Queue(), len(todo))
            stack.callback(trials.close)
            init_args = (*init_args, trials.queue)
        stack.enter_context(worker.one_thread_per_worker())
        pool = stack.enter_context(cf.ProcessPoolExecutor(
            workers, mp_context=ctx, initializer=worker.init_pool_worker, initargs=init_args))
        futures = {pool.submit(worker.run_scene_job, s, scene_dir): s for s in todo}
        procs = list((getattr(pool, "_processes", None) or {}).values())
        broken_by_ctrl_c: bool | None = None  # asked once: every scene in flight reports it
        try:
            for fut in cf.as_completed(futures):
                exc = fut.exception()
                if isinstance(exc, cf.process.BrokenProcessPool):
                    if broken_by_ctrl_c is None:
                        broken_by_ctrl_c = _ctrl_c_ended(procs)
                    if broken_by_ctrl_c:
                        raise KeyboardInterrupt
                if exc is not None:
                    check_disk_full(exc, futures[fut], scene_dir)
                finished(futures[fut], None if exc else fut.result(),
                         f"{type(exc).__name__}: {exc}" if exc else None)
        except KeyboardInterrupt:
            # stop (and reap: a zombie still counts as alive) the workers before the pool
            # forgets them, then remove their temp files; not wait for the scenes in flight
            _stop_workers(pool, scene_dir, todo)
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        except BaseException:  # a full disk: the scenes in flight end (and fail) on their own
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _ctrl_c_ended(procs: Sequence[Any]) -> bool:
    """Whether a pool worker exited on Ctrl-C (:func:`worker.init_pool_worker` exits with 130):
    the terminal sends it to the whole process group, and the pool can report the dead worker
    (``BrokenProcessPool`` on the scenes in flight) before the driver's own ``KeyboardInterrupt``
    arrives — those scenes were interrupted, not failed."""
    for proc in procs:
        proc.join(timeout=1.0)
    return any(proc.exitcode == 130 for proc in procs)


def _stop_workers(pool: cf.ProcessPoolExecutor, scene_dir: str, ids: Sequence[int]) -> None:
    """Terminate ``pool``'s processes and remove the temp files of the scenes they were
    writing (a scene file is atomic: no complete file is touched; workers that Ctrl-C ended
    themselves left theirs too)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(timeout=10)
    remove_dead_temp_files(Path(scene_dir), list(ids))
