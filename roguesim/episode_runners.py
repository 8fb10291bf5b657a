"""Where a dataset's episodes run, behind one interface (as stable-baselines3's vectorised-env
backends are): in this process, in a pool of worker processes, or as Ray tasks.

Every runner only computes; each finished episode comes back to this process, which writes it, so
the bytes written are the same whichever runner ran the episode.
"""

from __future__ import annotations

import abc
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from roguesim import dataset
from roguesim.errors import RoguesimError
from roguesim.generate_episode import produce_episode, stream_episode
from roguesim.generate_settings import GenerateSettings

if TYPE_CHECKING:
    from multiprocessing.pool import IMapIterator

# A finished episode, handed to the writer in this process.
Finished = dataset.StreamedEpisode | dataset.EncodedEpisode
BACKENDS = ("local", "ray")


class EpisodeRunner(abc.ABC):
    """Runs episodes and hands each finished one to `write` in this process (in any order).

    A runner is a context manager: whatever it starts (a cluster connection) lasts until exit."""

    #: whether `run` reports simulated frames through `on_frames` (for a progress bar over frames)
    reports_frames = True

    @abc.abstractmethod
    def run(
        self,
        settings: GenerateSettings,
        todo: Sequence[int],
        write: Callable[[Finished], None],
        on_frames: Callable[[int], None],
    ) -> None:
        """Run the episodes `todo`; `write` each as it finishes, `on_frames(n)` as frames are simulated."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release what the runner started."""

    def __enter__(self) -> EpisodeRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def check_backend(backend: str) -> None:
    """RoguesimError unless `backend` names a runner."""
    if backend not in BACKENDS:
        raise RoguesimError(
            f"generate_dataset.backend = {backend!r}: unknown; choose one of {', '.join(BACKENDS)}"
        )


def make_runner(backend: str, out: Path, workers: int) -> EpisodeRunner:
    """The runner for `backend` ("local": this process, or `workers` processes; "ray": Ray tasks)."""
    check_backend(backend)
    if backend == "ray":
        return RayRunner(workers)
    return SerialRunner(out) if workers == 1 else PoolRunner(out, workers)


class SerialRunner(EpisodeRunner):
    """One episode after another in this process, streamed to hidden temporaries in `out`."""

    def __init__(self, out: Path) -> None:
        self.out = out

    def close(self) -> None:
        """Nothing to release."""

    def run(
        self,
        settings: GenerateSettings,
        todo: Sequence[int],
        write: Callable[[Finished], None],
        on_frames: Callable[[int], None],
    ) -> None:
        for index in todo:
            write(stream_episode(self.out, settings, index, on_frames))


# ----------------------------------------------------------------------------- process pool

# Set in each pool worker by its initializer (a worker's own shared counter, not the parent's state).
_frame_counter: Any = None


def _worker_init(counter: Any) -> None:
    """Runs in each pool worker: Ctrl-C is the parent's to handle, and die with the parent."""
    global _frame_counter
    _frame_counter = counter
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            # PR_SET_PDEATHSIG = 1: a worker whose parent was killed (SIGKILL) is killed too.
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)
        except (OSError, AttributeError):
            pass
        if os.getppid() == 1:
            os._exit(1)


def _count_frames(n: int) -> None:
    with _frame_counter.get_lock():
        _frame_counter.value += n


def _pool_task(args: tuple[Path, GenerateSettings, int]) -> dataset.StreamedEpisode:
    out, settings, index = args
    return stream_episode(out, settings, index, _count_frames)


def _pool_context() -> multiprocessing.context.BaseContext:
    # fork starts workers without re-importing the main module (spawn would re-run an unguarded
    # `python -m roguesim` entry point); spawn where fork is not available.
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


class PoolRunner(EpisodeRunner):
    """Episodes in up to `workers` worker processes, each streaming to hidden temporaries in `out`
    (a single episode runs in this process)."""

    def __init__(self, out: Path, workers: int) -> None:
        self.out = out
        self.workers = workers

    def close(self) -> None:
        """Nothing to release: each run's pool ends with the run."""

    def run(
        self,
        settings: GenerateSettings,
        todo: Sequence[int],
        write: Callable[[Finished], None],
        on_frames: Callable[[int], None],
    ) -> None:
        if len(todo) <= 1:
            SerialRunner(self.out).run(settings, todo, write, on_frames)
            return
        ctx = _pool_context()
        counter = ctx.Value("q", 0)
        pool = ctx.Pool(min(self.workers, len(todo)), initializer=_worker_init, initargs=(counter,))
        shown = 0
        try:
            results: IMapIterator[dataset.StreamedEpisode] = pool.imap_unordered(
                _pool_task, [(self.out, settings, i) for i in todo], chunksize=1
            )
            remaining = len(todo)
            while remaining:
                try:
                    episode = results.next(timeout=0.25)
                except multiprocessing.TimeoutError:
                    episode = None
                value = counter.value
                on_frames(value - shown)
                shown = value
                if episode is not None:
                    write(episode)
                    remaining -= 1
            pool.close()
        except BaseException:
            # Interrupted or failed: stop every worker now, then drop the data files they were still
            # streaming (their processes are gone); nothing complete is touched.
            pool.terminate()
            pool.join()
            dataset.remove_stale_temporaries(self.out)
            raise
        finally:
            pool.join()


# ------------------------------------------------------------------------------------------ Ray


def import_ray() -> Any:
    """The `ray` module; RoguesimError saying how to install it when it is missing."""
    try:
        import ray
    except ImportError:
        raise RoguesimError(
            "generate_dataset.backend = 'ray' needs Ray, which is not installed: pip install 'roguesim[ray]' "
            "(or pip install 'ray>=2.9,<3')"
        ) from None
    return ray


class RayRunner(EpisodeRunner):
    """Episodes as Ray tasks; results come back to this process, which writes them (no shared disk).

    Entering connects: an existing ray.init() is used as it is; otherwise join the cluster named by
    RAY_ADDRESS, or start a local one with `workers` CPUs, shut down again on exit."""

    reports_frames = False  # Ray tasks report no frames

    def __init__(self, workers: int) -> None:
        self.ray = import_ray()  # a missing Ray is refused before anything is created
        self.workers = workers
        self._started = False

    def __enter__(self) -> RayRunner:
        ray = self.ray
        if ray.is_initialized():
            return self
        address = os.environ.get("RAY_ADDRESS")
        try:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=self.workers, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = f"the cluster at RAY_ADDRESS={address!r}" if address else "a local Ray cluster"
            raise RoguesimError(f"cannot start or join {where}: {' '.join(str(exc).split())[:200]}") from None
        self._started = True
        return self

    def close(self) -> None:
        """Shut down the cluster connection this runner started (not one it found)."""
        if self._started:
            self._started = False
            self.ray.shutdown()

    def run(
        self,
        settings: GenerateSettings,
        todo: Sequence[int],
        write: Callable[[Finished], None],
        on_frames: Callable[[int], None],
    ) -> None:
        if not todo:
            return
        ray = self.ray
        task = ray.remote(num_cpus=1, max_retries=2)(produce_episode)
        # Keep a bounded number of episodes in flight so finished ones do not pile up in the object store.
        in_flight = max(self.workers, int(ray.cluster_resources().get("CPU", self.workers))) * 2
        queue = list(todo)
        pending: list[Any] = []
        try:
            while queue or pending:
                while queue and len(pending) < in_flight:
                    pending.append(task.remote(settings, queue.pop(0)))
                done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
                for ref in done:
                    write(ray.get(ref))
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
