"""Runs: the engine driven through the simulator, as library code (no argparse).

:mod:`~omnikick.runs.episode` (one kick episode and its metrics), :mod:`~omnikick.runs.sweep`
(one kick per direction), :mod:`~omnikick.runs.stress` (random kicks under perturbations),
:mod:`~omnikick.runs.push` (the largest survived push), :mod:`~omnikick.runs.bench` (speed),
:mod:`~omnikick.runs.video` (an offscreen-rendered kick) and :mod:`~omnikick.runs.lola_serve`
(the simulation served as a LoLA robot). The commands in :mod:`omnikick.cli` call these.
"""
