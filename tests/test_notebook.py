"""examples/paper_in_a_notebook.ipynb: stored without outputs, and it runs in a Jupyter kernel
(Simulation 1, its step check, inline figures and 3D page, the controller comparison)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "examples" / "paper_in_a_notebook.ipynb"


def test_notebook_is_stored_without_outputs():
    """The repository's notebook has no outputs or execution counts (they are made by running)."""
    doc = json.loads(NOTEBOOK.read_text())
    code = [c for c in doc["cells"] if c["cell_type"] == "code"]
    assert code and all(c["outputs"] == [] and c["execution_count"] is None for c in code)


@pytest.mark.slow
def test_notebook_executes(tmp_path, monkeypatch):
    """Every cell runs without error in a kernel (quick horizons); the figures are PNGs in the
    cells, the playback page an iframe, the comparison a table of twelve runs."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("LAGCONS_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("LAGCONS_NOTEBOOK_OUT", str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(ROOT / "src"))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOK.parent)}},
    )
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "step check: max |q(dt) - q(dt/2)|" in text and "within the tolerance" in text
    pngs = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(pngs) >= 3  # torques, convergence, the comparison figure
    html = [o["data"]["text/html"] for o in outputs if "text/html" in o.get("data", {})]
    assert any(h.startswith("<iframe srcdoc=") and "lagcons-manifest" in h for h in html)
    # Simulation 1's progress: a bar in the cell, drawn to its end (no text on stderr)
    bars = [h for h in html if h.startswith('<div class="lagcons-progress"')]
    assert bars and 'value="1.0000"' in bars[-1]
    assert not any(o.get("name") == "stderr" for o in outputs)
    tables = [o["data"]["text/markdown"] for o in outputs if "text/markdown" in o.get("data", {})]
    assert sum(line.startswith("| (") for line in tables[0].splitlines()) == 12
    assert (tmp_path / "paper_switching.html").is_file()
