"""How to install an optional part: one hint string per extra, right for a clone of the repo.

linefollow is installed from its clone (it is not on a package index), so a hint names the
editable install of the extra, and ``make test``, which installs every extra.
"""

from __future__ import annotations


def install_hint(extra: str) -> str:
    """``pip install -e '.[EXTRA]'`` from the clone (or ``make test``, which has every extra)."""
    return f"pip install -e '.[{extra}]' in the linefollow clone (or make test: every extra)"


ROS_HINT = ("ROS 1 comes from Debian, not pip: in the clone run `make ros-deps` (apt-get installs "
            "python3-rospy and ros-core, then links them into .venv; see docs/ros.md)")
