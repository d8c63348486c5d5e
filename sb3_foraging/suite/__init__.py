"""The paper's experiments as one suite: named settings, resumable recorded runs, runs.csv, report.

``settings`` parses the suite YAML (``paper.yml`` ships the paper's), ``runner`` trains and
evaluates one run in its folder (no Ray) with the code it loaded at its start (``code_version``),
``table`` and ``report`` rebuild ``runs.csv`` and the report from the run folders, ``cli`` is
``scripts/reproduce.py`` (it hands the runs to :mod:`sb3_foraging.distributed.suite_tasks`, one
Ray task each).
"""
