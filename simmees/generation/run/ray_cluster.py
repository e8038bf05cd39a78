"""``simmees generate --backend ray``: the per-scene jobs of :mod:`simmees.generation.run.driver`
on the actors of a Ray cluster (optional extra: ``pip install 'simmees[ray]'``).

Each actor is one worker as in the local process pool: :func:`simmees.generation.run.worker.
init_worker` once (library, pybullet client), then :func:`~simmees.generation.run.worker.
run_scene_job` per scene, which writes the scene file atomically and returns its small manifest
entry. The driving process alone writes the manifest. The output folder must be on storage that
every node of the cluster writes to (a local instance: the same disk). The scenes are the same
files as the local backend's: every draw is seeded from (seed, scene id).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Any

from simmees.generation.run.errors import GenerateError, check_disk_full

log = logging.getLogger(__name__)

__all__ = ["RAY_HINT", "require_ray", "run_on_ray"]

RAY_HINT = "pip install 'simmees[ray]'"


def require_ray() -> Any:
    """The ``ray`` module, or :class:`~simmees.generation.run.errors.GenerateError` naming the
    install command."""
    try:
        import ray
    except ImportError as exc:
        raise GenerateError(f"--backend ray needs Ray, which is not installed ({exc}); install "
                            f"it with: {RAY_HINT}") from None
    return ray


class _SceneWorker:
    """Actor body: one pybullet client and library per actor process."""

    def __init__(self, init_args: tuple) -> None:
        from simmees.generation.run import worker

        worker.init_worker(*init_args)

    def run(self, scene_id: int, scene_dir: str) -> dict:
        from simmees.generation.run import worker

        return worker.run_scene_job(scene_id, scene_dir)


def run_on_ray(
    todo: Sequence[int], init_args: tuple, scene_dir: str,
    finished: Callable[[int, dict | None, str | None], None], workers: int | None = None,
    address: str | None = None,
) -> None:
    """Run scenes ``todo`` on Ray actors, calling ``finished(scene_id, entry, error)`` in this
    process as each completes (``error`` a one-line message, ``entry`` None then).

    ``init_args``: the arguments of :func:`~simmees.generation.run.worker.init_worker`.
    ``workers``: actors (default: the cluster's CPUs, at most one per scene). ``address``: an
    existing cluster (``auto``, ``HOST:PORT``, ``ray://HOST:PORT``); default a local instance
    started here (and shut down afterwards). A crashed actor fails its scene and is replaced.
    """
    ray = require_ray()
    started = not ray.is_initialized()
    if started:
        kw: dict[str, Any] = {"include_dashboard": False, "logging_level": logging.WARNING,
                              "configure_logging": False}
        if address:
            kw["address"] = address
        elif workers:
            kw["num_cpus"] = workers
        auth_error = getattr(ray.exceptions, "AuthenticationError", None)
        try:
            ray.init(**kw)
        except Exception as exc:
            if auth_error is None or not isinstance(exc, auth_error):
                raise
            raise GenerateError(
                f"the Ray cluster at {address} refused this driver: {exc}. Ray >= 2.61 "
                "clusters require a token: run this with the cluster's token in "
                "RAY_AUTH_TOKEN (`ray get-auth-token` on the head node prints it) and "
                "RAY_AUTH_MODE=token, as every node has it (docs/scale.md)") from None
    try:
        n = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        n = max(1, min(n, len(todo)))
        actor_cls = ray.remote(num_cpus=1)(_SceneWorker)
        queue = list(todo)
        running: dict[Any, tuple[int, Any]] = {}

        def submit(actor: Any) -> None:
            if queue:
                sid = queue.pop(0)
                running[actor.run.remote(sid, scene_dir)] = (sid, actor)

        for _ in range(n):
            submit(actor_cls.remote(init_args))
        log.info("ray: %d scenes on %d actor(s)", len(todo), n)
        while running:
            done, _ = ray.wait(list(running), num_returns=1)
            ref = done[0]
            sid, actor = running.pop(ref)
            try:
                entry = ray.get(ref)
            except ray.exceptions.RayActorError as exc:
                finished(sid, None, f"RayActorError: {str(exc).splitlines()[0]}")
                actor = actor_cls.remote(init_args)
            except Exception as exc:  # the scene's own error, raised in the actor
                cause = getattr(exc, "cause", None) or exc
                check_disk_full(cause, sid, scene_dir)
                finished(sid, None, f"{type(cause).__name__}: {str(cause).splitlines()[0]}")
            else:
                finished(sid, entry, None)
            submit(actor)
    finally:
        if started:
            ray.shutdown()
