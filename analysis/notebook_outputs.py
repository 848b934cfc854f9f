"""Execute analysis/walkthrough.ipynb and write it back with outputs small enough for git.

    PYTHONPATH=. python analysis/notebook_outputs.py [NOTEBOOK]

Every cell runs top to bottom (nbclient, no timing metadata); then the pictures are reduced to
64-colour PNGs (a figure ~10 kB instead of ~50 kB) and the inline playback's output (a
self-contained page of several MB) is dropped: it is regenerated when the cell runs.
``tests/test_notebook.py`` executes the notebook in CI and checks the committed file is in this
form (:func:`small_enough`).
"""

from __future__ import annotations

import base64
import io
import sys
import tempfile
from pathlib import Path

NOTEBOOK = Path(__file__).resolve().parent / "walkthrough.ipynb"
#: largest output kept (bytes of its JSON) and largest committed notebook (bytes)
MAX_OUTPUT = 24_000
MAX_NOTEBOOK = 96_000
_COLOURS = 64


def _small_png(data: str) -> str:
    from PIL import Image

    image = Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB")
    out = io.BytesIO()
    image.quantize(colors=_COLOURS).save(out, "PNG", optimize=True)
    return base64.b64encode(out.getvalue()).decode()


def reduce_outputs(notebook) -> None:
    """Quantize every PNG output and drop the outputs of cells whose output is an HTML page
    with an ``<iframe`` (the inline player); clears execution counts' timing metadata."""
    for cell in notebook.cells:
        if cell.cell_type != "code":
            continue
        cell.metadata.pop("execution", None)
        kept = []
        for output in cell.outputs:
            data = output.get("data", {})
            if "<iframe" in data.get("text/html", ""):
                continue
            if "image/png" in data:
                data["image/png"] = _small_png(data["image/png"])
            kept.append(output)
        cell.outputs = kept


def small_enough(path: Path) -> list[str]:
    """What makes the committed notebook too large for git (empty: nothing)."""
    import json

    import nbformat

    problems = []
    if path.stat().st_size > MAX_NOTEBOOK:
        problems.append(f"{path.name} is {path.stat().st_size} bytes > {MAX_NOTEBOOK}")
    for i, cell in enumerate(nbformat.read(path, as_version=4).cells):
        for output in cell.get("outputs", []):
            if len(json.dumps(output)) > MAX_OUTPUT:
                problems.append(f"cell {i}: an output of {len(json.dumps(output))} bytes")
    return problems


def main(path: Path = NOTEBOOK) -> None:
    import nbclient
    import nbformat

    notebook = nbformat.read(path, as_version=4)
    with tempfile.TemporaryDirectory() as folder:
        nbclient.NotebookClient(notebook, timeout=300, kernel_name="python3",
                                record_timing=False,
                                resources={"metadata": {"path": folder}}).execute()
    reduce_outputs(notebook)
    nbformat.write(notebook, path)
    print(f"{path}: {path.stat().st_size} bytes", *small_enough(path), sep="\n")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else NOTEBOOK)
