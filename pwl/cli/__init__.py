"""The ``pwl`` command line: argument parsing and one module per command group.

Owns the parser and the plain commands (:mod:`~pwl.cli.main`), argument types
(:mod:`~pwl.cli.args`), and the ``sweep`` (:mod:`~pwl.cli.sweep`),
``equilibrate``/``import``/``export`` (:mod:`~pwl.cli.interop`) and
``check-reference`` (:mod:`~pwl.cli.check`) commands.  User mistakes reach
it as :class:`pwl.errors.PwlInputError` and leave it as one line on stderr
with exit code 2.

May import anything in pwl; nothing outside this package imports it.
"""
