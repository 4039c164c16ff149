"""Exports that renderers and analysis tools read: USD (usd-core), VTK series (.pvd + .vtu, meshio), PLY
sequences (meshio), CSV.

    export(traj, "run.usda", "usd")      # points with time samples, springs as curves, cloth as a mesh
    export(traj, "vtk/", "vtk")          # series.pvd + frame_00000.vtu ... (ParaView)
    export(traj, "ply/", "ply")          # frame_00000.ply ... (Blender / Houdini sequence import)
    export(traj, "run.csv", "csv")       # frame, t, particle, x, y, z, vx, vy, vz

A file export is written atomically (``._atomic``); a folder export writes into a fresh temporary folder
that replaces nothing the user had until it is complete."""
from __future__ import annotations

import csv
import re
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InertiaError
from ._atomic import atomic_path
from .drawing import Scenery

if TYPE_CHECKING:  # pragma: no cover
    from ..trajectory import Trajectory

#: the export formats (the CLI's ``export --format`` choices)
FORMATS = ("usd", "vtk", "ply", "csv")


def _points3(x: np.ndarray) -> np.ndarray:
    """(N, 3) points: 2-D runs get z = 0."""
    return x if x.shape[1] == 3 else np.column_stack([x, np.zeros(len(x))])


def _cells(scenery: Scenery, n: int):
    cells = []
    if len(scenery.quads):
        cells.append(("quad", scenery.quads))
    if len(scenery.segments):
        cells.append(("line", scenery.segments))
    cells.append(("vertex", np.arange(n)[:, None]))
    return cells


def _folder(target: Path):
    """A temporary folder next to target, renamed onto it by _publish. Made by mkdir, not mkdtemp (0700), so
    that the export gets the mode of any folder the user makes (0777 less the umask)."""
    import secrets
    target.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = target.parent / f".{target.name}.{secrets.token_hex(4)}"
        try:
            tmp.mkdir()
            return tmp
        except FileExistsError:
            continue


def _publish(tmp: Path, target: Path):
    """Move the finished export onto target. An existing target is replaced only when it holds nothing but
    an earlier export (frame_NNNNN.vtu / .ply, series.pvd): other files are never deleted."""
    if target.exists():
        if not target.is_dir() or not all(re.fullmatch(r"frame_\d+\.(vtu|ply)|series\.pvd", p.name)
                                          for p in target.iterdir()):
            shutil.rmtree(tmp)
            raise InertiaError(f"{target}: exists and holds other files; export into a new or empty folder")
        shutil.rmtree(target)
    tmp.rename(target)


def export_vtk(traj: Trajectory, folder: Path) -> Path:
    """Write a VTK series for ParaView: ``folder``/series.pvd and one binary frame_NNNNN.vtu per frame.

    Each .vtu holds the frame's points (m; z = 0 in 2-D) with the cells quad (the cloth), line (the other
    springs) and vertex (every particle), and the point data ``velocity`` (m/s) and ``mass`` (kg); series.pvd
    gives each file its time, s. Needs meshio.

    Args:
        traj: the trajectory to export.
        folder: the folder to write; an existing one is replaced only if it holds nothing but an earlier export.

    Returns:
        The path of series.pvd (the file ParaView opens).

    Raises:
        InertiaError: ``folder`` exists and holds other files (nothing is deleted).
    """
    from xml.sax.saxutils import quoteattr  # (it loads urllib and http.client: imported here only)

    import meshio
    scenery = Scenery(traj)
    tmp = _folder(folder)
    try:
        entries = []
        cells = _cells(scenery, traj.x.shape[1])
        for k in range(traj.frames):
            name = f"frame_{k:05d}.vtu"
            mesh = meshio.Mesh(_points3(traj.x[k]), cells,
                               point_data={"velocity": _points3(traj.v[k]), "mass": traj.mass})
            meshio.write(tmp / name, mesh, file_format="vtu", binary=True)
            entries.append(f'    <DataSet timestep="{float(traj.t[k])!r}" part="0" file={quoteattr(name)}/>')
        (tmp / "series.pvd").write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                                        "  <Collection>\n" + "\n".join(entries) + "\n  </Collection>\n"
                                        "</VTKFile>\n")
    except Exception:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _publish(tmp, folder)
    return folder / "series.pvd"


def export_ply(traj: Trajectory, folder: Path) -> Path:
    """Write one binary PLY per frame, ``folder``/frame_00000.ply ... (Blender's and Houdini's sequence import).

    Each file holds the frame's points (m; z = 0 in 2-D) and, for cloth, its quads as faces. Needs meshio.

    Args:
        traj: the trajectory to export.
        folder: the folder to write; an existing one is replaced only if it holds nothing but an earlier export.

    Returns:
        ``folder``.

    Raises:
        InertiaError: ``folder`` exists and holds other files (nothing is deleted).
    """
    import meshio
    scenery = Scenery(traj)
    tmp = _folder(folder)
    try:
        cells = [("quad", scenery.quads.astype(np.int32))] if len(scenery.quads) else []
        for k in range(traj.frames):
            mesh = meshio.Mesh(_points3(traj.x[k]), cells)
            meshio.write(tmp / f"frame_{k:05d}.ply", mesh, file_format="ply", binary=True)
    except Exception:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _publish(tmp, folder)
    return folder


def export_csv(traj: Trajectory, path: Path) -> Path:
    """Write every frame's particles as rows of a CSV file, written atomically.

    The columns are ``frame, t, particle, x, y[, z], vx, vy[, vz]`` (t in s, positions in m, velocities in
    m/s), one row per particle per frame; numbers are written at full precision (Python's repr).

    Args:
        traj: the trajectory to export.
        path: the CSV file.

    Returns:
        ``path``.
    """
    dim = traj.dim
    axes = "xyz"[:dim]
    n = traj.x.shape[1]
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "t", "particle", *axes, *(f"v{a}" for a in axes)])
        for k in range(traj.frames):
            block = np.column_stack([np.full(n, k), np.full(n, traj.t[k]), np.arange(n), traj.x[k], traj.v[k]])
            for row in block:
                w.writerow([int(row[0]), repr(float(row[1])), int(row[2]), *(repr(float(c)) for c in row[3:])])
    return path


def export_usd(traj: Trajectory, path: Path) -> Path:
    """/Run/particles (UsdGeom.Points; positions and velocities time-sampled, widths by mass), /Run/springs
    (BasisCurves, linear, two points each), /Run/cloth (Mesh of the grid quads); one time code per frame at
    the trajectory's frame rate, time code k = frame k. Positions are also kept in double precision in the
    primvar ``inertia:positions`` (point3d[]). The stage is y up, one metre per unit (z = 0 in 2-D); the file
    is written atomically.

    Args:
        traj: the trajectory to export.
        path: the USD file: ``.usda`` (text), ``.usdc`` (binary) or ``.usd``.

    Returns:
        ``path``.

    Raises:
        InertiaError: usd-core is not installed (``pip install 'inertia[usd]'``).
    """
    try:
        from pxr import Usd
    except ImportError:
        raise InertiaError("USD export needs usd-core: pip install 'inertia[usd]'") from None
    with atomic_path(path, keep_suffix=True) as tmp:
        stage = Usd.Stage.CreateNew(str(tmp))
        _fill_stage(stage, traj)
        stage.GetRootLayer().Save()
        del stage
    return path


def _fill_stage(stage, traj: Trajectory) -> None:
    from pxr import Sdf, UsdGeom, Vt
    scenery = Scenery(traj)
    segments, quads = scenery.segments, scenery.quads
    stage.SetTimeCodesPerSecond(traj.fps)
    stage.SetFramesPerSecond(traj.fps)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(traj.frames - 1)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/Run")
    stage.SetDefaultPrim(root.GetPrim())
    root.GetPrim().SetCustomDataByKey("inertia:scene", traj.scene.get("name", ""))
    pts = UsdGeom.Points.Define(stage, "/Run/particles")
    widths = 0.01 * scenery.span * np.sqrt(traj.mass / traj.mass.max())
    pts.CreateWidthsAttr(Vt.FloatArray.FromNumpy(widths.astype(np.float32)))
    pos64 = pts.GetPrim().CreateAttribute("primvars:inertia:positions", Sdf.ValueTypeNames.Point3dArray)
    springs = cloth = None
    if len(segments):
        springs = UsdGeom.BasisCurves.Define(stage, "/Run/springs")
        springs.CreateTypeAttr(UsdGeom.Tokens.linear)
        springs.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(segments), 2, np.int32)))
        springs.CreateWidthsAttr(Vt.FloatArray([0.002 * scenery.span]))
    if len(quads):
        cloth = UsdGeom.Mesh.Define(stage, "/Run/cloth")
        cloth.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(quads), 4, np.int32)))
        cloth.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
        cloth.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    for k in range(traj.frames):
        P = _points3(traj.x[k])
        V = _points3(traj.v[k])
        pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(P.astype(np.float32)), k)
        pts.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(V.astype(np.float32)), k)
        pos64.Set(Vt.Vec3dArray.FromNumpy(np.ascontiguousarray(P)), k)
        if springs is not None:
            springs.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(P[segments].reshape(-1, 3).astype(np.float32)), k)
        if cloth is not None:
            cloth.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(P.astype(np.float32)), k)


def export(traj: Trajectory, path, fmt: str) -> Path:
    """Export a trajectory: ``fmt`` one of usd (path .usd/.usda/.usdc), vtk and ply (path a folder), csv.

    Args:
        traj: the trajectory to export.
        path: the file (usd, csv) or folder (vtk, ply) to write.
        fmt: one of FORMATS: ``"usd"`` (``export_usd``), ``"vtk"`` (``export_vtk``), ``"ply"``
            (``export_ply``) or ``"csv"`` (``export_csv``).

    Returns:
        What was written: the USD or CSV file, the VTK series.pvd, or the PLY folder.

    Raises:
        InertiaError: an unknown format, a USD path without a USD suffix, or a folder that holds other files.

    Example:
        ```python
        from inertia.output.export import export
        traj = inertia.read_trajectory("out/rope/trajectory.h5")
        export(traj, "rope.csv", "csv")
        export(traj, "rope_vtk", "vtk")        # rope_vtk/series.pvd for ParaView
        ```
    """
    path = Path(path)
    if fmt not in FORMATS:
        raise InertiaError(f"unknown export format {fmt!r}; formats: {', '.join(FORMATS)}")
    if fmt == "usd":
        if path.suffix not in (".usd", ".usda", ".usdc"):
            raise InertiaError(f"{path}: a USD export needs a .usd, .usda or .usdc file name")
        return export_usd(traj, path)
    if fmt == "csv":
        return export_csv(traj, path)
    return export_vtk(traj, path) if fmt == "vtk" else export_ply(traj, path)
