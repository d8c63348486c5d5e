"""The floor that brings Ray: training across processes and machines.

Everything below it (games, envs, agents, analysis, population) imports no Ray and runs in one
process. :mod:`.rounds` trains the agents of one population in synchronous rounds, one Ray actor
per agent (``ExperimentConfig(rounds="parallel")``); :mod:`.suite_tasks` runs many populations as
Ray tasks, one CPU each (the suite's runs); :mod:`.cluster` starts or joins Ray for both. Nothing is imported here, so that each module of this floor pulls in only
what it uses.
"""
