"""The ``linefollow`` sub-commands that are nothing but a command: one module each.

Each module has ``add_parser(sub, name, help_text)`` and ``run(args) -> int``, as the modules
that are both a library and a command (``compare``, ``calibrate``, ``limit``, ``sweep``,
``bench``, ``ros.cli``, ``ros.replay``). ``cli.COMMANDS`` lists them all. A command module
imports nothing heavy at import time (torch, rospy, matplotlib): all are imported to build
``--help``.
"""
