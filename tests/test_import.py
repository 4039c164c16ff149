"""Importing inertia, and running a scene with its outputs, change nothing outside inertia: no environment
variable, no matplotlib backend."""
import subprocess
import sys
import textwrap


def test_import_and_a_run_with_outputs_leave_the_environment_and_the_backend_alone(tmp_path):
    code = textwrap.dedent(f"""
        import os, matplotlib
        matplotlib.use("pdf")
        before = dict(os.environ)
        import inertia
        assert dict(os.environ) == before, set(os.environ.items()) ^ set(before.items())
        inertia.run("rope", out={str(tmp_path)!r}, duration=0.1)
        assert matplotlib.get_backend() == "pdf", matplotlib.get_backend()
        changed = set(os.environ) - set(before)
        # PARDISO's MKL settings are made when PARDISO is first used, and only then
        assert changed <= {{"MKL_CBWR", "PYPARDISO_MKL_RT"}}, changed
        print("ok")
    """)
    env = {k: v for k, v in __import__("os").environ.items() if k != "MPLBACKEND"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_import_inertia_leaves_the_heavy_libraries_for_the_commands_that_need_them():
    """``import inertia`` loads no SciPy, Numba, matplotlib, h5py or trimesh; the first use of a public name
    loads what it needs, and every name in ``__all__`` resolves."""
    code = textwrap.dedent("""
        import sys
        import inertia
        heavy = ("scipy", "numba", "matplotlib", "h5py", "trimesh")
        print(sorted(m for m in sys.modules if m.split(".")[0] in heavy))
        inertia.Springs
        print("numba" in sys.modules, all(callable(getattr(inertia, n)) or n == "INTEGRATORS" for n in inertia.__all__))
        print(inertia.trajectory.MemoryRecorder.__name__)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("\n")[:3] == ["[]", "True True", "MemoryRecorder"], out.stdout


def test_every_lazy_name_imports_from_its_package_and_is_listed_by_dir():
    """In a fresh interpreter per package (nothing loaded yet): each name of the package's lazy table is listed
    by dir() before it is loaded, and ``from PACKAGE import NAME`` gives the object its submodule defines; the
    three packages share one loader (inertia._lazy)."""
    code = textwrap.dedent("""
        import importlib, sys
        package = importlib.import_module(sys.argv[1])
        table = package._LAZY
        assert set(table) <= set(dir(package)), set(table) - set(dir(package))
        assert package.__getattr__.__module__ == "inertia._lazy", package.__getattr__.__module__
        for name, module in table.items():
            namespace = {}
            exec(f"from {sys.argv[1]} import {name}", namespace)
            defined = getattr(importlib.import_module(f"{sys.argv[1]}.{module}"), name)
            assert namespace[name] is defined, name
        print(len(table))
    """)
    for package, least in (("inertia", 30), ("inertia.sweeps", 3), ("inertia.liveapp", 2)):
        out = subprocess.run([sys.executable, "-c", code, package], capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, (package, out.stderr[-2000:])
        assert int(out.stdout) >= least, (package, out.stdout)


def test_repulsion_and_memory_recorder_are_public_names():
    import inertia
    from inertia.forces.repulsion import Repulsion
    from inertia.trajectory import MemoryRecorder
    assert {"Repulsion", "MemoryRecorder"} <= set(inertia.__all__)
    assert (inertia.Repulsion, inertia.MemoryRecorder) == (Repulsion, MemoryRecorder)
