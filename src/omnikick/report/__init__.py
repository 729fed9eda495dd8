"""What the commands write and print: atomic files, JSON and tables, plots.

:mod:`~omnikick.report.atomic` (a file is either the old one or the whole new one),
:mod:`~omnikick.report.output` (strict JSON, the human-readable tables) and
:mod:`~omnikick.report.plots` (matplotlib, an optional dependency imported on use).
"""
