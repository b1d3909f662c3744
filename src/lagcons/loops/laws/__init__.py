"""The shipped laws' fast forms: each law's fleet form (numpy) and compiled form.

The per-robot methods in :mod:`lagcons.control` are the laws' definitions; the forms
here compute the same for the whole fleet, and each law's backend table
(``law.backends()``) lists them. ``tests/test_laws.py`` holds every form equal.
"""
