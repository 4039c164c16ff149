"""A Python process of its own that draws a run's pictures (preview.png, the movie), started before the run so
that matplotlib and Pillow load on another core while the run simulates.

    with DrawingWorker() as worker:          # starts the process; it imports what drawing needs
        traj = ...                           # the run
        worker.submit("movie", traj, out / "movie.mp4")
        worker.results()                     # every job's return value; the first error raised here

Jobs travel as pickles over the process's stdin and stdout (a plain subprocess of ``sys.executable``: the same
on every platform, no multiprocessing start method, no re-import of ``__main__``). A worker that cannot start
or dies, or one made with ``process=False``, runs its jobs in this process instead, so the outputs are the same
either way; an error in a job is raised here as the same kind of error (InertiaError, OSError) with its
message (a job run here raises its own exception). The worker stops mid-job when
its stdin closes (this process left the ``with`` block by an exception, Ctrl-C included, or was killed): its
temporary files are removed and nothing the user had is touched."""
from __future__ import annotations

import gc
import os
import pickle
import subprocess
import sys
from pathlib import Path

from ..errors import InertiaError
from ._atomic import atomic_path

#: what the process runs: the tree this module comes from first on the path, so that it imports this inertia
_BOOT = "import sys; sys.path.insert(0, sys.argv[1]); from inertia.output._worker import serve; serve()"
#: how long a stopped worker may take to remove its temporary files before it is killed, s
_GRACE = 10.0


def _job(name: str):
    """The function a job names: "movie" (``movie.render``) or "preview" (``preview.write_preview``); each
    takes (traj, path, ...)."""
    if name == "movie":
        from .movie import render
        return render
    if name == "preview":
        from .preview import write_preview
        return write_preview
    raise ValueError(f"no drawing job {name!r}")


def _preload() -> None:
    """Import what the jobs need while the caller still simulates; a failure shows when a job runs."""
    try:
        import imageio_ffmpeg  # noqa: F401
        import mpl_toolkits.mplot3d.art3d  # noqa: F401
        from matplotlib.backends import backend_agg  # noqa: F401
        from PIL import Image  # noqa: F401

        from .. import trajectory  # noqa: F401  (what a pickled Trajectory is made of)
        from . import movie, preview  # noqa: F401
    except Exception:  # noqa: BLE001  (the job that needs it raises the error with its message)
        pass


def _here(job) -> tuple:
    """Run a job in this process: ``("ok", value)``, or ``("raise", the exception)``."""
    name, args, kwargs = job
    try:
        return "ok", _job(name)(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001  (raised by results() once every job has run)
        return "raise", exc


def _reply(job) -> tuple:
    """Run a job (``_here``) for the worker's pipe: ``("ok", value)``, or the error as ``(kind, message)``."""
    kind, value = _here(job)
    if kind == "ok":
        return kind, value
    for known in (InertiaError, OSError):
        if isinstance(value, known):
            return known.__name__, str(value)
    import traceback  # a bug: its traceback goes back to the caller
    return "Exception", "".join(traceback.format_exception(value))


def serve() -> None:
    """The worker process: preload, then run each pickled ``(name, args, kwargs)`` read from stdin and write
    back its reply, until stdin closes; stdin closing mid-job stops the job (KeyboardInterrupt)."""
    import queue
    import signal
    import threading
    jobs: queue.Queue = queue.Queue()
    busy, ended = threading.Event(), threading.Event()
    stopping = []

    def stop(*_) -> None:  # Ctrl-C reaches the caller too, which then closes stdin: the one way to stop, once
        if ended.is_set() and not stopping:
            stopping.append(True)
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, stop)
    replies = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # a stray print goes to stderr, not into the replies

    def read() -> None:  # the jobs as they come; at the end of stdin, stop the job under way
        try:
            while True:
                jobs.put(pickle.load(sys.stdin.buffer))
        except (EOFError, OSError, pickle.UnpicklingError):
            ended.set()
            if busy.is_set():
                import _thread
                _thread.interrupt_main()
            jobs.put(None)

    try:
        threading.Thread(target=read, daemon=True).start()
        _preload()
        gc.freeze()  # what is loaded stays: the collections while drawing skip it
        while (job := jobs.get()) is not None:
            busy.set()
            if ended.is_set():  # the caller is gone: start nothing
                break
            reply = _reply(job)
            busy.clear()
            pickle.dump(reply, replies, protocol=pickle.HIGHEST_PROTOCOL)
            replies.flush()
    except (KeyboardInterrupt, BrokenPipeError):  # stopped, or the caller is gone: it reports what happened
        sys.exit(130)
    # every job is done and its reply flushed: end without the interpreter's teardown, as multiprocessing's
    # children do
    sys.stderr.flush()
    os._exit(0)


class DrawingWorker:
    """One drawing process, started now (it preloads while the caller works); ``submit`` jobs, then collect
    them with ``results``. Jobs run one after the other, in the order submitted.

    Args:
        process: start the process; False: the jobs run in this process, when ``results`` is called.
    """

    def __init__(self, process: bool = True):
        self._jobs: list[tuple[str, tuple, dict]] = []  # submitted and not collected
        self._proc = None  # no process: the jobs run here
        if not process:
            return
        root = str(Path(__file__).resolve().parents[2])
        try:
            self._proc = subprocess.Popen([sys.executable, "-c", _BOOT, root], stdin=subprocess.PIPE,
                                          stdout=subprocess.PIPE)
        except (OSError, ValueError):  # no process to be had
            pass

    def submit(self, name: str, traj, path, **kwargs) -> None:
        """Send a job: ``name`` ("movie": ``movie.render``, or "preview": ``preview.write_preview``) drawn from
        ``traj`` into the file ``path``, with that function's keyword arguments ``kwargs``."""
        _job(name)  # an unknown name fails here, not in the worker
        job = (name, (traj, Path(path)), kwargs)
        self._jobs.append(job)
        if self._proc is not None:
            try:
                pickle.dump(job, self._proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
                self._proc.stdin.flush()
            except Exception:  # noqa: BLE001  (the worker is gone, or the job does not pickle)
                self._stop(abort=True)  # results() runs the jobs here

    def results(self) -> list:
        """Wait for every submitted job: their return values, in order; the first job's error raised here
        (InertiaError, OSError, or RuntimeError with the worker's traceback; a job run here raises its own)
        once all have ended."""
        replies = []
        for job in self._jobs:
            reply = None
            if self._proc is not None:
                try:
                    reply = pickle.load(self._proc.stdout)
                except (EOFError, OSError, pickle.UnpicklingError):  # the worker died: the rest run here
                    self._stop(abort=True)
            replies.append(reply or _here(job))
        self._jobs = []
        for kind, value in replies:
            if kind == "raise":
                raise value
            if kind == "InertiaError":
                raise InertiaError(value)
            if kind == "OSError":
                raise OSError(value)
            if kind != "ok":
                raise RuntimeError(f"drawing the run's pictures failed:\n{value}")
        return [value for _, value in replies]

    def _stop(self, abort: bool) -> None:
        """End the process: with no job of its own under way (nothing of it on disk) at once, else by closing
        its stdin (it stops the job and removes its temporary file) and waiting for it; with ``abort``, remove
        the temporary files of the jobs not collected as well."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        if not self._jobs:  # idle, or still loading what it needs: nothing to finish
            proc.kill()
        try:
            proc.stdin.close()
        except OSError:
            pass
        try:
            proc.wait(timeout=_GRACE)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        finally:
            proc.stdout.close()
            if abort:
                for _, (_, path), _ in self._jobs:
                    try:
                        atomic_path(path, keep_suffix=True).discard()
                    except OSError:  # still open in a process that is ending (Windows): nothing to do
                        pass

    def __enter__(self) -> DrawingWorker:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self._stop(abort=exc_type is not None or bool(self._jobs))
        return False
