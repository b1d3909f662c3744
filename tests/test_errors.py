"""The exception hierarchy: one base class, values carried."""

import lagcons


def test_every_error_derives_from_the_base():
    """Every exported exception is a LagconsError."""
    for name in lagcons.errors.__all__:
        cls = getattr(lagcons, name)
        assert issubclass(cls, lagcons.LagconsError), name


def test_errors_carry_value_and_valid():
    """value and valid are kept on the instance."""
    err = lagcons.ShapeError("q has shape (3,), expected (2,)", value=(3,), valid=(2,))
    assert err.value == (3,) and err.valid == (2,)
    assert isinstance(err, ValueError)


def test_import_is_light():
    """import lagcons does not import meshcat or matplotlib."""
    import os
    import subprocess
    import sys

    code = "import sys, lagcons; print('meshcat' in sys.modules, 'matplotlib' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    assert out.stdout.split() == ["False", "False"]
