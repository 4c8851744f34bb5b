"""Regenerates docs/rviz.png: `ros sim` + `ros drive --markers` on a private roscore, rviz on the
package's config under Xvfb, a screenshot with ImageMagick's `import` after SECONDS of driving.

    .venv/bin/python scripts/rviz-screenshot.py 60

Needs `apt install rviz xvfb imagemagick` (not dependencies of the tests or of `make ros-deps`).
"""

import os
import subprocess
import sys
import time

from linefollow.config import QLearningConfig
from linefollow.learners.qlearning import train_qlearning
from linefollow.ros.harness import RosMaster
from linefollow.world.track import race_city

seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
m = RosMaster()
with m:
    train_qlearning(race_city(), QLearningConfig(episodes=300), seed=0).table.save(m.tmp / "q.npy")
    m.spawn(["ros", "sim"], "sim")
    m.spawn(["ros", "drive", "--q-table", str(m.tmp / "q.npy"), "--markers"], "drive")
    display = ":77"
    xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", "1000x720x24"],
                            start_new_session=True)
    env = dict(m.env, DISPLAY=display, LIBGL_ALWAYS_SOFTWARE="1")
    with open(m.tmp / "rviz.log", "w") as log:
        rviz = subprocess.Popen(["rviz", "-d", "src/linefollow/ros/rviz/linefollow.rviz"], env=env,
                                stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        time.sleep(seconds)
        subprocess.run(["import", "-window", "root", "docs/rviz.png"], env=env, check=True)
    finally:
        for p in (rviz, xvfb):
            os.killpg(p.pid, 15)
            p.wait(10)
m.cleanup()
