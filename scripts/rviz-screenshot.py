# Regenerates docs/rviz.png: ros sim + ros drive --markers + rviz under Xvfb (apt: rviz xvfb
# imagemagick; not CI dependencies). Usage: .venv/bin/python scripts/rviz-screenshot.py SECONDS
import os, time, subprocess, sys
from linefollow.ros.harness import RosMaster
from linefollow.ros.launcher import launch_env
m = RosMaster()
with m:
    from linefollow.ros.latency import distinct_table
    import linefollow.training as tr, linefollow.track as tk
    from linefollow.config import QLearningConfig
    res = tr.train_qlearning(tk.race_city(), QLearningConfig(episodes=300), seed=0)
    res.table.save(m.tmp / "q.npy")
    sim = m.spawn(["ros", "sim"], "sim")
    drv = m.spawn(["ros", "drive", "--q-table", str(m.tmp / "q.npy"), "--markers"], "drv")
    disp = ":77"
    xvfb = subprocess.Popen(["Xvfb", disp, "-screen", "0", "1000x720x24"], start_new_session=True)
    env = dict(m.env, DISPLAY=disp, LIBGL_ALWAYS_SOFTWARE="1")
    rviz = subprocess.Popen(["rviz", "-d", "src/linefollow/ros/rviz/linefollow.rviz"], env=env,
                            stdout=open(m.tmp / "rviz.log", "w"), stderr=subprocess.STDOUT, start_new_session=True)
    time.sleep(float(sys.argv[1]))
    subprocess.run(["import", "-window", "root", "docs/rviz.png"], env=env, check=True)
    print(open(m.tmp / "rviz.log").read()[-2000:])
    print(m.output(drv)[-800:])
    for p in (rviz, xvfb):
        os.killpg(p.pid, 15); p.wait(10)
