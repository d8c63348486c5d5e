"""The command-line programs, installed as console scripts (``setup.cfg``) and run by ``scripts/``.

``sb3f-train`` / ``python -m sb3_foraging.cli.train`` (:mod:`.train`), ``sb3f-evaluate``
(:mod:`.evaluate`) and ``sb3f-enjoy`` (:mod:`.enjoy`): the same flags as ``scripts/train.py``,
``scripts/evaluate.py`` and ``scripts/enjoy.py``, which only call these ``main`` functions. This is
the top floor: it parses flags and calls the library, nothing below imports it.
"""
