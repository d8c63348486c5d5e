"""Every example of the README and docs runs as written, on a tiny budget.

The ``bash`` blocks are read as a (very) small shell: ``\\`` continuations, ``&&`` / ``;`` / ``&``,
comments, redirections, ``for VAR in ...; do ... done``, ``export`` and ``$VAR``. Each
``python scripts/<name>.py ...`` runs in-process (``main(argv)``) in a fresh folder, with the
flags exactly as written plus a tiny budget (:func:`tiny`); later flags win in argparse, and the
tiny ``-params`` go before the written ones so that the example's own values win. ``python``
blocks run as they are, in document order (the README loads the agents its first command
trained). What is not run says why: ``pip install`` (the extras it names must exist), this very
test suite, server administration (``sudo``), and the PostgreSQL examples when no server is
given (``SB3F_POSTGRES_URL``, which ``.ci/run`` sets).
"""

from __future__ import annotations

import configparser
import glob
import importlib.util
import os
import re
import shlex
import shutil
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: folders of the repository the examples read (the pretrained populations); the curves they plot
#: (``CURVES``) are copied instead, since other examples write where they lie
SHIPPED = ("pretrained",)
CURVES = ("results/**/curve.csv", "benchmarks/results/*.csv")
DOCS = ["README.md", "docs/optuna.md", "docs/architecture.md"]
PG_URL = os.environ.get("SB3F_POSTGRES_URL")
DB_HOST_URL = re.compile(r"postgresql(\+\w+)?://[^\s\"']*@db-host:5432/optuna")

TINY_PARAMS = ["n_envs:4", "n_steps:8", "batch_size:16", "n_epochs:1"]


def code_blocks(path):
    """``(language, text, first line number)`` of the fenced blocks of a markdown file."""
    out, lang, buf, start = [], None, [], 0
    for number, line in enumerate(open(os.path.join(ROOT, path), encoding="utf-8"), 1):
        fence = re.match(r"^\s*```(\w*)\s*$", line)
        if fence and lang is None:
            lang, buf, start = fence.group(1) or "text", [], number + 1
        elif fence:
            out.append((lang, "".join(buf), start))
            lang = None
        elif lang is not None:
            buf.append(line)
    return out


def logical_lines(text):
    """Lines with their ``\\`` continuations joined."""
    return [line for line in re.sub(r"\\\n", " ", text).splitlines()]


def expand(line, env):
    return re.sub(r"\$\{?(\w+)\}?", lambda m: env.get(m.group(1), m.group(0)), line)


def commands(text, env):
    """The simple commands (argv lists) of a bash block; ``export`` updates ``env`` on the way."""
    lines = logical_lines(text)
    out = []
    i = 0
    while i < len(lines):
        line = lines[i]
        loop = re.match(r"^\s*for (\w+) in ([^;]+);\s*do\s*$", line)
        if loop:  # for VAR in A B; do ... done
            body = []
            i += 1
            while not re.match(r"^\s*done\b", lines[i]):
                body.append(lines[i])
                i += 1
            for value in loop.group(2).split():
                out += commands("\n".join(body), {**env, loop.group(1): value})
            i += 1
            continue
        line = re.sub(r"\s\d*>&\d+", " ", line)               # 2>&1
        line = re.sub(r"(?<!\S)\d*>>?\s*\S+", " ", line)        # > file
        lex = shlex.shlex(expand(line, env), posix=True, punctuation_chars=True)
        lex.whitespace_split = True
        argv = []
        for token in list(lex) + [";"]:
            if token in ("&&", ";", "&", "||"):
                if argv and argv[0] == "export":
                    for assignment in argv[1:]:
                        key, _, value = assignment.partition("=")
                        env[key] = value
                elif argv:
                    out.append(argv)
                argv = []
            else:
                argv.append(token)
        i += 1
    return out


def _set(argv, flags, value, add=True):
    for k, token in enumerate(argv):
        if token in flags:
            argv[k + 1] = value
            return
    if add:
        argv += [flags[0], value]


def tiny(script, argv):
    """The example's flags with a tiny budget (see the module docstring)."""
    argv = list(argv)
    if script == "train.py":
        _set(argv, ("-n", "--n-timesteps"), "64")
        _set(argv, ("--eval-episodes",), "2")
        _set(argv, ("--num-threads",), "1")
        if "-optimize" in argv or "--optimize-hyperparameters" in argv:
            _set(argv, ("--n-trials",), "2")
            _set(argv, ("--n-evaluations",), "1")
            _set(argv, ("--max-total-trials",), "2", add=False)
            _set(argv, ("--n-startup-trials",), "1", add=False)
        _set(argv, ("--trial-id",), "0", add=False)  # the tiny sweep above has trials 0 and 1
        at = next((k for k, t in enumerate(argv) if t in ("-params", "--hyperparams")), None)
        if at is None:
            argv += ["-params", *TINY_PARAMS]
        else:
            argv[at + 1:at + 1] = TINY_PARAMS
    elif script == "evaluate.py":
        argv += ["--n-episodes", "4", "--decode-episodes", "60", "30", "--decode-seeds", "1", "--no-progress",
                 "--threads", "1"]
    elif script == "reproduce.py":
        argv += ["--suite", _tiny_suite(), "--budget", "64", "--num-cpus", "2", "--out", "paper"]
        _set(argv, ("--seeds",), "0", add=False)
    elif script == "enjoy.py":
        argv += ["-n", "1"]
    elif script == "probes.py":
        argv += ["--steps", "256", "--log-every", "128", "--out", "probes", "--verbose", "0"]
        if "-optimize" in argv:
            _set(argv, ("--n-trials",), "2")
            _set(argv, ("--n-evaluations",), "1")
            _set(argv, ("--n-startup-trials",), "1", add=False)
            _set(argv, ("--eval-episodes",), "8")
        at = next((k for k, t in enumerate(argv) if t in ("-params", "--hyperparams")), None)
        if at is None:
            argv += ["-params", *TINY_PARAMS]
        else:
            argv[at + 1:at + 1] = TINY_PARAMS
    return argv


def _tiny_suite() -> str:
    """The paper's suite with tiny hyperparameters and evaluations, in the current folder."""
    import yaml

    from sb3_foraging.suite.settings import default_suite_file

    with open(default_suite_file(), encoding="utf-8") as handle:
        data = yaml.safe_load(handle)
    data["defaults"].update(eval_every=32, eval_episodes=2, checkpoint_every=32,
                            hyperparams=dict(p.split(":") for p in TINY_PARAMS),
                            evaluation={"n_episodes": 4, "decoding": False, "plots": False})
    data["defaults"]["hyperparams"] = {k: int(v) for k, v in data["defaults"]["hyperparams"].items()}
    with open("tiny_suite.yml", "w", encoding="utf-8") as handle:
        yaml.safe_dump(data, handle)
    return os.path.abspath("tiny_suite.yml")


_SCRIPTS = {}


def script_main(name, folder="scripts"):
    if name not in _SCRIPTS:
        spec = importlib.util.spec_from_file_location(f"_doc_script_{name[:-3]}", os.path.join(ROOT, folder, name))
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _SCRIPTS[name] = module.main
    return _SCRIPTS[name]


def extras():
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(ROOT, "setup.cfg"))
    return set(cfg["options.extras_require"])


def run_command(argv, where):
    """Run one simple command; returns None, or why it was not run."""
    if argv[0] == "pip":
        for arg in argv:
            named = re.match(r"^\.\[([\w,]+)\]$", arg)
            if named:
                missing = set(named.group(1).split(",")) - extras()
                assert not missing, f"{where}: no extra {sorted(missing)} in setup.cfg"
        return "installs the project (already installed)"
    if argv[0] == "sudo":
        return "server administration"
    if any(DB_HOST_URL.search(a) for a in argv):
        if not PG_URL:
            return "needs a PostgreSQL server (SB3F_POSTGRES_URL)"
        argv = [DB_HOST_URL.sub(lambda m: PG_URL.replace("postgresql://", f"postgresql{m.group(1) or ''}://", 1), a)
                for a in argv]
    if argv[0] == "mkdir":
        for folder in (a for a in argv[1:] if not a.startswith("-")):
            os.makedirs(folder, exist_ok=True)
        return None
    if argv[0] == "wait":
        return None
    if argv[0] == "optuna":
        exe = os.path.join(os.path.dirname(sys.executable), "optuna")
        proc = subprocess.run([exe, *argv[1:]], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, f"{where}: {shlex.join(argv)}\n{proc.stderr[-3000:]}"
        return None
    if argv[:3] == ["python", "-m", "pytest"]:
        return "this test suite"
    if "--address" in argv:
        return "needs a running Ray cluster (--address)"
    assert argv[0] == "python" and argv[1].startswith(("scripts/", "benchmarks/")), \
        f"{where}: unknown command {shlex.join(argv)}"
    script, folder = os.path.basename(argv[1]), os.path.dirname(argv[1])
    if folder == "benchmarks" and script != "probes.py":
        return "a benchmark (minutes of machine time)"
    if folder == "benchmarks" and "--summary" in argv:
        os.makedirs("probes", exist_ok=True)
        argv = [*argv, "--out", "probes"]
    full = tiny(script, argv[2:]) if "--summary" not in argv else argv[2:]
    try:
        result = script_main(script, folder)(full)
        code = None if folder == "benchmarks" else result  # benchmark mains return their numbers
    except SystemExit as exc:
        code = exc.code
    assert code in (0, None), f"{where}: {shlex.join(argv)} (run as {shlex.join(full)}) exited {code}"
    return None


@pytest.mark.slow
@pytest.mark.parametrize("doc", DOCS)
def test_every_example_runs_as_written(doc, tmp_path, monkeypatch):
    import optuna

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    for shipped in SHIPPED:  # what the repository ships for the examples to read, as in a checkout
        if os.path.exists(os.path.join(ROOT, shipped)):
            os.symlink(os.path.join(ROOT, shipped), tmp_path / shipped)
    for pattern in CURVES:
        for curve in glob.glob(os.path.join(ROOT, pattern), recursive=True):
            copy = tmp_path / os.path.relpath(curve, ROOT)
            copy.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(curve, copy)
    env, ran, skipped = {}, [], []
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # its handler may hold an earlier test's stderr
    try:
        for lang, text, line in code_blocks(doc):
            where = f"{doc}:{line}"
            if lang == "python":
                exec(compile(text, where, "exec"), {"__name__": "__doc_example__"})
                ran.append(where)
            elif lang == "bash":
                for argv in commands(text, env):
                    why = run_command(argv, where)
                    (skipped if why else ran).append((where, shlex.join(argv), why))
    finally:
        optuna.logging.set_verbosity(verbosity)
    allowed = {"installs the project (already installed)", "this test suite", "server administration",
               "needs a PostgreSQL server (SB3F_POSTGRES_URL)", "needs a running Ray cluster (--address)"}
    assert {why for *_, why in skipped} <= allowed, skipped
    if doc != "docs/architecture.md":
        assert ran, f"no example of {doc} ran"


# --------------------------------------------------------------------------- the little shell itself
def test_the_little_shell_reads_loops_variables_comments_and_redirections():
    text = ('export U="postgresql://u:pw@db-host:5432/optuna"\n'
            "mkdir -p logs/x && python scripts/train.py -n 5 \\\n    --storage \"$U\"   # a comment\n"
            "for w in 0 1; do\n  python scripts/train.py --seed $w --num-threads 1 > logs/w_$w.txt 2>&1 &\ndone\nwait\n")
    assert commands(text, {}) == [
        ["mkdir", "-p", "logs/x"],
        ["python", "scripts/train.py", "-n", "5", "--storage", "postgresql://u:pw@db-host:5432/optuna"],
        ["python", "scripts/train.py", "--seed", "0", "--num-threads", "1"],
        ["python", "scripts/train.py", "--seed", "1", "--num-threads", "1"],
        ["wait"],
    ]


def test_tiny_keeps_the_written_flags_and_their_values_win():
    argv = tiny("train.py", ["--env", "ScoreG-v0", "-n", "2000000", "-params", "n_steps:64", "--seed", "1"])
    assert argv[:4] == ["--env", "ScoreG-v0", "-n", "64"]
    assert argv[4:10] == ["-params", *TINY_PARAMS, "n_steps:64"] and argv[10:12] == ["--seed", "1"]
