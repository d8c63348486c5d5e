"""What a newcomer installs: the defaults ship as package data, CI runs the README's test command."""

import configparser
import os
import re
import shutil
import subprocess
import sys
import zipfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
YAML = os.path.join(ROOT, "hyperparams", "rppo.yml")


def readme_commands():
    """The two commands at the top of the README (its first bash block)."""
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    block = re.search(r"```bash\n(.*?)```", text, re.S).group(1)
    return [line.strip() for line in block.splitlines() if line.strip()]


# --------------------------------------------------------------------------- the defaults
def test_the_repository_yaml_is_the_packaged_one():
    from sb3_foraging.population.experiment import default_hyperparams_file

    link = os.path.join(ROOT, "hyperparams")  # where rl-zoo users look: a link to the package data
    assert os.path.islink(link) and os.readlink(link) == os.path.join("sb3_foraging", "hyperparams")
    path = default_hyperparams_file()
    assert path == os.path.join(ROOT, "sb3_foraging", "hyperparams", "rppo.yml")
    assert os.path.realpath(path) == os.path.realpath(YAML)  # one file: hyperparams/ links to the package's
    assert not os.path.islink(os.path.dirname(path))
    assert default_hyperparams_file("ppo_lstm") == path


def _source_copy(dest):
    """The files a build reads (the top-level hyperparams/ link kept as a link)."""
    for name in ("pyproject.toml", "setup.cfg", "README.md"):
        shutil.copy(os.path.join(ROOT, name), dest)
    os.symlink(os.path.join("sb3_foraging", "hyperparams"), os.path.join(dest, "hyperparams"))
    shutil.copytree(os.path.join(ROOT, "sb3_foraging"), os.path.join(dest, "sb3_foraging"), symlinks=True,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """(the built wheel, the folder it is unpacked in, a folder outside both)."""
    tmp_path = tmp_path_factory.mktemp("wheel")
    src, out, site, elsewhere = (tmp_path / d for d in ("src", "dist", "site", "elsewhere"))
    for d in (src, out, elsewhere):
        d.mkdir()
    _source_copy(src)
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                           str(src), "-w", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (built,) = out.glob("sb3_foraging-*.whl")
    with zipfile.ZipFile(built) as zf:
        zf.extractall(site)
    return built, site, elsewhere


def test_a_wheel_ships_the_defaults_and_train_finds_them_without_the_source_tree(wheel):
    built, site, elsewhere = wheel
    with zipfile.ZipFile(built) as zf:
        assert zf.read("sb3_foraging/hyperparams/rppo.yml") == open(YAML, "rb").read()
    # the unpacked wheel alone, imported from another folder (as after `pip install .`)
    code = (
        "import os, sb3_foraging\n"
        "from sb3_foraging.population.experiment import default_hyperparams_file, load_entry\n"
        f"assert os.path.dirname(sb3_foraging.__file__) == {str(site / 'sb3_foraging')!r}, sb3_foraging.__file__\n"
        "path = default_hyperparams_file()\n"
        f"assert path.startswith({str(site)!r}), path\n"
        "entry, where = load_entry('ScoreG-v0')\n"
        "assert entry['n_envs'] >= 1, entry\n"
        "print(where)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(site))
    proc = subprocess.run([sys.executable, "-c", code], cwd=elsewhere, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "[ScoreG-v0]" in proc.stdout


COMMANDS = {"sb3f-train": "sb3_foraging.cli.train:main", "sb3f-evaluate": "sb3_foraging.cli.evaluate:main",
            "sb3f-enjoy": "sb3_foraging.cli.enjoy:main"}


def test_the_wheel_installs_the_commands_and_they_run_without_the_source_tree(wheel):
    """`pip install .` gives sb3f-train / sb3f-evaluate / sb3f-enjoy (console scripts of the wheel's
    entry points) and `python -m sb3_foraging.cli.<name>`; both run from the installed package."""
    built, site, elsewhere = wheel
    with zipfile.ZipFile(built) as zf:
        (name,) = [n for n in zf.namelist() if n.endswith(".dist-info/entry_points.txt")]
        points = configparser.ConfigParser()
        points.read_string(zf.read(name).decode("utf-8"))
    assert dict(points["console_scripts"]) == COMMANDS
    env = dict(os.environ, PYTHONPATH=str(site))
    for command, target in COMMANDS.items():
        module = target.split(":")[0]
        proc = subprocess.run([sys.executable, "-m", module, "--help"], cwd=elsewhere, env=env, capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode == 0 and "usage:" in proc.stdout, (command, proc.stderr[-2000:])
        code = f"import {module} as m, os; assert m.__file__.startswith({str(site)!r}), m.__file__"
        assert subprocess.run([sys.executable, "-c", code], cwd=elsewhere, env=env, timeout=120).returncode == 0
    # an argument error is one line and a pointer to --help, not the usage block
    proc = subprocess.run([sys.executable, "-m", "sb3_foraging.cli.train", "-n", "0"], cwd=elsewhere, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 2 and "usage:" not in proc.stderr, proc.stderr
    assert "-n/--n-timesteps must be >= 1" in proc.stderr and "--help" in proc.stderr


def test_the_scripts_are_thin_entry_points_of_the_package():
    for name in ("train", "evaluate", "enjoy"):
        text = open(os.path.join(ROOT, "scripts", f"{name}.py"), encoding="utf-8").read()
        assert f"from sb3_foraging.cli.{name} import" in text and len(text.splitlines()) < 25, name


# --------------------------------------------------------------------------- the README's test command
def test_ci_runs_exactly_the_readme_test_command():
    test_command = readme_commands()[1]
    assert test_command == 'pip install -e ".[test]" && python -m pytest -q'
    lines = [line.strip() for line in open(os.path.join(ROOT, ".ci", "run"), encoding="utf-8")
             if line.strip() and not line.lstrip().startswith("#")]
    assert lines[-1] == test_command


def test_the_test_extra_brings_what_the_tests_need():
    """CI exports SB3F_POSTGRES_URL, so the README's `.[test]` must bring the PostgreSQL driver."""
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(ROOT, "setup.cfg"))
    extras = {name: [r.strip() for r in value.splitlines() if r.strip()]
              for name, value in cfg["options.extras_require"].items()}
    names = {re.split(r"[=<>!~\[; ]", r)[0].lower() for r in extras["test"]}
    assert {"pytest", "hypothesis", "psycopg2-binary"} <= names
    assert set(extras["postgres"]) <= set(extras["test"])  # same pins: CI and README agree


def test_readme_top_commands_are_unchanged():
    assert readme_commands() == [
        "pip install -e . && python scripts/train.py --algo rppo --env ScoreG-v0 -n 200000 --eval-episodes 500",
        'pip install -e ".[test]" && python -m pytest -q',
    ]


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_ci_script_is_valid_bash():
    assert subprocess.run(["bash", "-n", os.path.join(ROOT, ".ci", "run")], timeout=60).returncode == 0
