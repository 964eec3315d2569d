"""Parameter studies: a study file, Optuna's search, trials on Ray, results nothing loses.

:mod:`~finken.study.spec` reads and checks a study file, :mod:`~finken.study.expression`
its objective and constraints, :mod:`~finken.study.trial` runs one trial's seeds (in a
Ray worker), :mod:`~finken.study.engine` drives the search, :mod:`~finken.study.results`
writes and shows what a study found. ``finken study`` (:mod:`finken.cli.study`) is the
command; Ray and Optuna come with ``pip install 'finken[study]'``.
"""
