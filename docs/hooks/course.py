"""MkDocs hook: the course, notebooks/*.ipynb executed by the build and shown as pages course/NAME.md with
their outputs (text and figures); a link to ``../notebooks/NAME.ipynb`` on any page leads to that page.

The notebooks are committed without outputs; tests/test_notebooks.py executes them and checks the values they
compute. An executed notebook is cached in build/docs/course/ until it or src/inertia changes.
"""
from __future__ import annotations

import base64
import json
import logging
import os
import posixpath
import re
import sys
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _build_cache import CACHE, ROOT, source_key  # noqa: E402

NOTEBOOKS = ROOT / "notebooks"
log = logging.getLogger("mkdocs.hooks.course")
LINK = re.compile(r"\]\((?:\.\./)*notebooks/([\w-]+)\.ipynb(#[\w-]*)?\)")


def execute(path: Path) -> dict:
    """The notebook executed top to bottom in a fresh kernel (cwd: a scratch folder), as a dict."""
    import nbclient
    import nbformat
    out = CACHE / "course" / path.stem
    cached, stamp = out / "executed.ipynb", out / "source-hash"
    key = source_key(path)
    if cached.exists() and stamp.exists() and stamp.read_text() == key:
        return json.loads(cached.read_text())
    log.info("course: executing %s", path.name)
    out.mkdir(parents=True, exist_ok=True)
    nb = nbformat.read(path, as_version=4)
    try:
        nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                resources={"metadata": {"path": str(out)}}).execute()
    except Exception as exc:  # a failing cell: the build fails, naming the notebook
        raise PluginError(f"course: {path.name} failed:\n{str(exc)[-3000:]}") from exc
    nbformat.write(nb, cached)
    stamp.write_text(key)
    return json.loads(cached.read_text())


def _text(value) -> str:
    return "".join(value) if isinstance(value, list) else value


def to_markdown(nb: dict, stem: str, config, files) -> str:
    """The executed notebook as Markdown: its Markdown cells, its code as Python blocks, its printed output as
    text blocks and its figures as PNG files beside the page."""
    parts = [f"<!-- executed from notebooks/{stem}.ipynb by docs/hooks/course.py -->"]
    figure = 0
    for cell in nb["cells"]:
        source = _text(cell["source"]).rstrip()
        if cell["cell_type"] == "markdown":
            parts.append(source.replace("](../docs/", "](../"))
            continue
        if cell["cell_type"] != "code" or not source:
            continue
        code = "\n".join(line for line in source.splitlines() if not line.startswith("%")).strip("\n")
        if code:
            parts.append(f"```python\n{code}\n```")
        checked = "results" in cell.get("metadata", {}).get("tags", [])
        for output in cell.get("outputs", []):
            data = output.get("data", {})
            if output["output_type"] == "stream" and output.get("name") == "stdout":
                text = "```text\n" + _text(output["text"]).rstrip() + "\n```"
                if checked:  # the measurements tests/test_notebooks.py checks: folded
                    text = '??? note "What tests/test_notebooks.py checks"\n\n' + "\n".join(
                        "    " + line if line else "" for line in text.splitlines())
                parts.append(text)
            elif "image/png" in data:
                figure += 1
                name = f"course/{stem}-{figure}.png"
                files.append(File.generated(config, name, content=base64.b64decode(_text(data["image/png"]))))
                parts.append(f"![figure {figure} of {stem}]({posixpath.basename(name)})")
            elif "text/plain" in data:
                parts.append("```text\n" + _text(data["text/plain"]).rstrip() + "\n```")
            elif output["output_type"] == "error":
                raise PluginError(f"course: {stem}.ipynb raised {output['ename']}")
    return "\n\n".join(parts) + "\n"


def on_files(files, config):
    os.environ.setdefault("MPLBACKEND", "Agg")
    for path in sorted(NOTEBOOKS.glob("*.ipynb")):
        markdown = to_markdown(execute(path), path.stem, config, files)
        files.append(File.generated(config, f"course/{path.stem}.md", content=markdown))
    return files


def on_page_markdown(markdown: str, page, config, files) -> str:
    here = posixpath.dirname(page.file.src_uri)

    def course_link(m: re.Match) -> str:
        return f"]({posixpath.relpath(f'course/{m.group(1)}.md', here or '.')}{m.group(2) or ''})"
    if page.file.src_uri.startswith("course/"):
        markdown = re.sub(r"\]\(([\w-]+)\.ipynb(#[\w-]*)?\)", lambda m: f"]({m.group(1)}.md{m.group(2) or ''})",
                          markdown)
    return LINK.sub(course_link, markdown)
