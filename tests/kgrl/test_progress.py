"""Progress bars start no thread, so a run can still fork its figure worker after one."""

import subprocess
import sys

CHECK = """
import threading
from kgrl.progress import progress_bar, run_bar
from kgrl.experiments.background import in_background

for _ in progress_bar(range(3), desc="x"):
    pass
with run_bar(2, "runs") as on_done:
    on_done({}); on_done({})
print(threading.active_count())
finish = in_background(lambda receive: None)
print("fn", finish.__name__)
finish(None)
"""


def test_a_bar_leaves_no_thread_behind_and_the_figures_still_fork():
    # a fresh interpreter: tqdm's monitor thread, once started, lives as long as the process
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    threads, kind = out.stdout.split("\n")[:2]
    assert threads == "1", out.stdout  # the main thread alone (tqdm's monitor would make it 2)
    assert kind.split()[1] == "finish", kind  # forked: the child's finisher, not the inline lambda
