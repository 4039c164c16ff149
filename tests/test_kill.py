"""Crash safety: a run killed with SIGKILL at any moment never replaces or corrupts the outputs already in its
folder, and its trajectory.h5.part holds the frames flushed before the kill, readable by every command and
resumable to the uninterrupted run's result."""
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import inertia
from inertia.cli import main

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")


def _files(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir() if not p.name.endswith(".part")}


def test_sigkill_at_random_moments_keeps_both_promises(tmp_path):
    out = tmp_path / "out"
    inertia.run("rope", out=out, duration=0.1)
    before = _files(out)
    reference = inertia.run("rope", duration=80.0)  # about 7 s: the kills land while it runs
    rng = random.Random(7)
    for trial in range(10):
        run = subprocess.Popen([sys.executable, "-m", "inertia", "run", "rope", "--duration", "80", "-o", str(out),
                                "--no-movie", "-q"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        part = out / "trajectory.h5.part"
        deadline = time.monotonic() + 60.0
        while not part.exists() and time.monotonic() < deadline:  # the recording has started
            time.sleep(0.02)
        time.sleep(rng.uniform(0.0, 4.0))  # a random moment of the recording (the run takes about 7 s)
        run.send_signal(signal.SIGKILL)
        run.wait()
        assert _files(out) == before, trial  # never replaced, never touched
        traj = inertia.read_trajectory(part)
        np.testing.assert_array_equal(traj.x, reference.x[:traj.frames])  # every flushed frame, intact
        for command in (["export", str(part), "--format", "csv", "-o", str(tmp_path / "k.csv")],
                        ["view", str(part), "-o", str(tmp_path / "k.html")]):
            assert main(command) == 0, (trial, command)
        if trial < 2:  # resuming the killed run gives the uninterrupted run's frames
            back = inertia.resume(out, preview=False)
            np.testing.assert_array_equal(back.x, reference.x)
            (out / "trajectory.h5").unlink()
            for name, data in before.items():
                (out / name).write_bytes(data)
        part.unlink(missing_ok=True)
