"""The drawing worker of ``inertia run``: what it draws is what this process draws, byte for byte; its errors come
back as the same errors; a worker that dies leaves its jobs to this process; and stopping it (an exception,
Ctrl-C, the caller killed, ffmpeg failing) leaves nothing half-written and nothing of the user's replaced."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import inertia
from inertia.cli import main
from inertia.errors import InertiaError
from inertia.output._worker import DrawingWorker
from inertia.output.movie import render
from inertia.output.preview import write_preview

POSIX = pytest.mark.skipif(os.name != "posix", reason="needs POSIX signals and a shell script as ffmpeg")


def _group_alive(pgid: int) -> bool:
    """Whether a process of the group ``pgid`` still runs (an orphan that ended but waits for a reaper, as in a
    container without an init, counts as ended)."""
    if not os.path.isdir("/proc/self"):
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return False
        return True
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # ended while being read
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            return True
    return False


@pytest.fixture(scope="module")
def rope():
    traj = inertia.run("rope", duration=0.3)
    traj.summary = {"diverged": False}
    return traj


def test_the_worker_draws_what_this_process_draws(rope, tmp_path):
    render(rope, tmp_path / "here.mp4", progress=False)
    write_preview(rope, tmp_path / "here.png", title="rope")
    with DrawingWorker() as worker:
        worker.submit("preview", rope, tmp_path / "there.png", title="rope")
        worker.submit("movie", rope, tmp_path / "there.mp4", progress=False)
        assert worker.results() == [tmp_path / "there.png", rope.frames]
    for suffix in ("png", "mp4"):
        assert (tmp_path / f"there.{suffix}").read_bytes() == (tmp_path / f"here.{suffix}").read_bytes()


def test_errors_come_back_as_the_same_errors_after_every_job_ran(rope, tmp_path):
    with DrawingWorker() as worker:
        worker.submit("movie", rope, tmp_path / "m.avi")
        worker.submit("preview", rope, tmp_path / "p.png")
        with pytest.raises(InertiaError, match="must be .mp4 or .gif"):
            worker.results()
    assert (tmp_path / "p.png").is_file()  # the job after the failed one was drawn
    with DrawingWorker() as worker:
        worker.submit("preview", rope, tmp_path / "no such folder" / "p.png")
        with pytest.raises(OSError, match="no such folder"):
            worker.results()


def test_a_dead_worker_leaves_its_jobs_to_this_process(rope, tmp_path):
    write_preview(rope, tmp_path / "here.png")
    for moment in ("before", "after"):  # the worker killed before the job is sent, or while it waits for it
        with DrawingWorker() as worker:
            if moment == "before":
                worker._proc.kill()
                worker._proc.wait()
            worker.submit("preview", rope, tmp_path / f"{moment}.png")
            if moment == "after":
                worker._proc.kill()
            assert worker.results() == [tmp_path / f"{moment}.png"]
        assert (tmp_path / f"{moment}.png").read_bytes() == (tmp_path / "here.png").read_bytes()


def test_a_job_that_does_not_pickle_runs_here(rope, tmp_path):
    import dataclasses
    write_preview(rope, tmp_path / "here.png")
    odd = dataclasses.replace(rope, summary={"diverged": False, "callback": lambda: None})
    with DrawingWorker() as worker:
        worker.submit("preview", odd, tmp_path / "odd.png")
        assert worker.results() == [tmp_path / "odd.png"]
    assert (tmp_path / "odd.png").read_bytes() == (tmp_path / "here.png").read_bytes()


def test_leaving_by_an_exception_stops_the_job_and_removes_its_part_file(tmp_path):
    long = inertia.run("rope", duration=6.0)  # a movie of 181 frames: the exception comes while it is drawn
    (tmp_path / "m.mp4").write_text("the user's")
    with pytest.raises(ZeroDivisionError):
        with DrawingWorker() as worker:
            worker.submit("movie", long, tmp_path / "m.mp4", progress=False)
            proc = worker._proc
            while not (tmp_path / "m.part.mp4").exists() and proc.poll() is None:
                time.sleep(0.01)
            1 / 0
    assert proc.poll() is not None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.mp4"]
    assert (tmp_path / "m.mp4").read_text() == "the user's"


@POSIX
def test_a_failing_ffmpeg_is_a_message_and_the_old_movie_stays(tmp_path, capfd, monkeypatch):
    fake = tmp_path / "ffmpeg"
    fake.write_text("#!/bin/sh\nhead -c 3000000 > /dev/null\necho 'disk full' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(fake))
    out = tmp_path / "out"
    out.mkdir()
    (out / "movie.mp4").write_text("the user's")
    assert main(["run", "rope", "--duration", "0.5", "-o", str(out), "-q"]) == 2
    err = capfd.readouterr().err
    assert "inertia: error:" in err and "Broken pipe" in err and "Traceback" not in err
    assert (out / "movie.mp4").read_text() == "the user's"
    assert sorted(p.name for p in out.iterdir()) == ["movie.mp4", "preview.png", "summary.json", "trajectory.h5"]


@POSIX
@pytest.mark.parametrize("how", ["Ctrl-C", "SIGKILL"])
def test_a_run_stopped_while_its_movie_is_drawn_leaves_the_old_movie(how, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "movie.mp4").write_text("the user's")
    run = subprocess.Popen([sys.executable, "-m", "inertia", "run", "rope", "--duration", "6", "-o", str(out), "-q"],
                           start_new_session=True, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120.0
    while not (out / "movie.part.mp4").exists() and time.monotonic() < deadline and run.poll() is None:
        time.sleep(0.01)
    if how == "Ctrl-C":  # the terminal sends it to the whole process group
        os.killpg(run.pid, signal.SIGINT)
    else:
        run.kill()
    err = run.communicate(timeout=120)[1]
    assert run.returncode == (130 if how == "Ctrl-C" else -signal.SIGKILL), err
    if how == "Ctrl-C":
        assert err.strip() == "inertia: interrupted"
    for _ in range(600):  # the worker of a killed run notices that its caller is gone, cleans up and ends
        if not _group_alive(run.pid):
            break
        time.sleep(0.05)
    else:
        pytest.fail("the worker outlived its run")
    assert (out / "movie.mp4").read_text() == "the user's"
    assert not (out / "movie.part.mp4").exists()


def test_a_worker_without_a_process_draws_here_and_raises_the_jobs_own_error(rope, tmp_path):
    write_preview(rope, tmp_path / "direct.png", title="rope")
    with DrawingWorker(process=False) as worker:
        assert worker._proc is None
        worker.submit("preview", rope, tmp_path / "no such folder" / "p.png")
        worker.submit("preview", rope, tmp_path / "here.png", title="rope")
        with pytest.raises(FileNotFoundError):  # the exception itself, not one rebuilt from its message
            worker.results()
    assert (tmp_path / "here.png").read_bytes() == (tmp_path / "direct.png").read_bytes()


def test_inertia_run_and_the_python_run_draw_the_same_preview(tmp_path):
    """``inertia run`` (the worker) and ``inertia.run(..., out=...)`` (this process) go through one function:
    the same outputs, preview.png byte for byte."""
    assert main(["run", "rope", "--duration", "0.4", "-o", str(tmp_path / "cli"), "--no-movie", "-q"]) == 0
    inertia.run("rope", tmp_path / "api", duration=0.4)
    for out in ("cli", "api"):
        assert sorted(p.name for p in (tmp_path / out).iterdir()) == ["preview.png", "summary.json", "trajectory.h5"]
    assert (tmp_path / "cli" / "preview.png").read_bytes() == (tmp_path / "api" / "preview.png").read_bytes()
