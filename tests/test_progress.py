"""lagcons.sim.progress: where a run's progress shows (terminal, Jupyter cell, nowhere)."""

from __future__ import annotations

import sys
import types

import pytest

from lagcons.sim import progress


class _Handle:
    """A stand-in for IPython's DisplayHandle: records what is shown."""

    def __init__(self, shown: list) -> None:
        self.shown = shown

    def update(self, obj: object) -> None:
        self.shown.append(obj.data)


@pytest.fixture
def fake_kernel(monkeypatch):
    """This process looks like a Jupyter kernel: ipykernel loaded, a shell with a kernel."""
    shown: list[str] = []
    monkeypatch.setitem(sys.modules, "ipykernel", types.ModuleType("ipykernel"))
    import IPython
    import IPython.display

    shell = types.SimpleNamespace(kernel=object())
    monkeypatch.setattr(IPython, "get_ipython", lambda: shell)

    def display(obj, display_id=False):
        shown.append(obj.data)
        return _Handle(shown)

    monkeypatch.setattr(IPython.display, "display", display)
    return shown


def test_default_progress_shows_only_where_someone_watches(monkeypatch):
    """progress=None: nothing when stderr is not a terminal and this is no Jupyter kernel."""
    monkeypatch.delitem(sys.modules, "ipykernel", raising=False)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    assert not progress.in_notebook()
    assert progress.progress_callback(None, 1.0) is None
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert isinstance(progress.progress_callback(None, 1.0), progress.ProgressBar)


def test_in_a_jupyter_kernel_the_bar_is_in_the_cell(fake_kernel, monkeypatch):
    """In a kernel, progress=None and True draw an HTML bar in the cell, updated in place."""
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    assert progress.in_notebook()
    bar = progress.progress_callback(None, 2.0)
    assert isinstance(bar, progress.NotebookProgress)
    assert isinstance(progress.progress_callback(True, 2.0), progress.NotebookProgress)
    assert progress.progress_callback(False, 2.0) is None
    bar(2.0, 2.0)  # the end is always drawn
    assert fake_kernel[0].startswith('<div class="lagcons-progress"')
    assert 'value="1.0000"' in fake_kernel[-1] and "100.0%" in fake_kernel[-1]
    assert "t = 2.000 / 2.000 s" in fake_kernel[-1]
