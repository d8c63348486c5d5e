"""The suite's Ray tasks when the driver is stopped: every running task hears the stop at its next
safe point (``raise_if_stop_requested``, which the suite's runs poll after every agent's turn),
saves, and the driver waits until it has ended, so no save is cut off by Ray's shutdown; a queued
task is cancelled and never starts."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "RAY_USAGE_STATS_ENABLED": "0", "PYTHONUNBUFFERED": "1"}

pytestmark = pytest.mark.slow

#: a driver whose tasks take three seconds to "save" when they are stopped (bodies defined in
#: __main__ travel to the workers by value); the saved file records which stop it heard
DRIVER = textwrap.dedent('''
    import os, sys, time
    from sb3_foraging.distributed.cluster import ray_session
    from sb3_foraging.distributed.suite_tasks import run_tasks
    from sb3_foraging.utils.signals import install_stop_handlers, raise_if_stop_requested, stop_exit_status

    def body(folder, name, node):
        open(os.path.join(folder, name + ".started"), "w").close()
        try:
            while True:  # a training loop and its safe points
                raise_if_stop_requested()
                time.sleep(0.05)
        except KeyboardInterrupt as exc:
            time.sleep(3)  # a checkpoint that takes its time
            with open(os.path.join(folder, name + ".saved"), "w") as handle:
                handle.write(type(exc).__name__)
            raise

    if __name__ == "__main__":
        folder = sys.argv[1]
        with ray_session(None, 1):
            install_stop_handlers()
            try:  # one CPU: the second task waits in Ray's queue
                run_tasks(body, [((folder, "first"), {}), ((folder, "queued"), {})], lambda *a: None, num_cpus=1)
            except KeyboardInterrupt as exc:
                open(os.path.join(folder, "driver.stopped"), "w").close()
                sys.exit(stop_exit_status(exc))
''')


def test_a_stopped_driver_waits_for_its_tasks_to_save(tmp_path, start_process):
    script = tmp_path / "driver.py"
    script.write_text(DRIVER, encoding="utf-8")
    proc = start_process([sys.executable, str(script), str(tmp_path)], cwd=ROOT, env=ENV,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 120
    while not (tmp_path / "first.started").exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.1)
    assert (tmp_path / "first.started").exists(), proc.communicate()[0] if proc.poll() is not None else "no start"
    start = time.time()
    proc.send_signal(signal.SIGTERM)
    output = proc.communicate(timeout=120)[0]
    assert proc.returncode == 143, output
    assert (tmp_path / "driver.stopped").exists() and (tmp_path / "first.saved").exists(), output
    assert os.path.getmtime(tmp_path / "first.saved") <= os.path.getmtime(tmp_path / "driver.stopped")
    assert (tmp_path / "first.saved").read_text() == "Terminated"  # the driver's SIGTERM, passed on
    assert not (tmp_path / "queued.started").exists()  # cancelled in the queue: never ran
    assert time.time() - start < 60, output  # nothing waited for the task that never started


def test_a_local_ray_runs_its_workers_at_the_drivers_priority(tmp_path):
    """Ray's workers would add a niceness of 15 and lose their CPU to any neighbour; a Ray started
    by the package keeps them at the driver's (here 3), unless the environment says otherwise."""
    script = textwrap.dedent('''
        import os, ray
        from sb3_foraging.distributed.cluster import ray_session
        os.nice(3)
        with ray_session(None, 1):
            print("niceness", ray.get(ray.remote(lambda: os.nice(0)).remote()))
    ''')
    base = os.nice(0)
    if base + 3 >= 19:
        pytest.skip(f"this process runs at niceness {base}: Ray's default and ours would both read 19")
    env = {k: v for k, v in ENV.items() if k != "RAY_worker_niceness"}
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=240)
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"niceness {base + 3}" in out.stdout, out.stdout
