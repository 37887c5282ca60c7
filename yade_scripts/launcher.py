"""Leave the `yade` launcher for a plain /usr/bin/python3 process.

`yade -x case.py` opens, before it runs the script, a Python console on TCP 9000 and an
unauthenticated XML-RPC server on TCP 21000, both on all interfaces (any local user can pause
the run through the latter; docs/yade.md).  A simulation has no business listening
on the network, and `import yade` under /usr/bin/python3 opens nothing.  So a case that finds
itself inside the launcher replaces the process (exec) by /usr/bin/python3 running the same
script with the same arguments: the servers' sockets are not inheritable and close with the
old image.  OMP_NUM_THREADS, which the launcher sets from -j, passes through the environment.
"""
import os
import sys

DEBIAN_PYTHON = "/usr/bin/python3"


def started_by_yade_launcher():
    """The launcher keeps its own argv in sys.yade_argv and hands the script sys.argv = [script, args...]."""
    return hasattr(sys, "yade_argv")


def leave_yade_launcher():
    """Call first thing in a case file; returns only when not inside the launcher."""
    if not started_by_yade_launcher():
        return
    script = os.path.abspath(sys.argv[0])
    sys.stdout.flush()
    sys.stderr.write(f"{os.path.basename(script)}: leaving the yade launcher for {DEBIAN_PYTHON} "
                     "(the launcher's network servers, if it opened any, close now)\n")
    sys.stderr.flush()
    os.execv(DEBIAN_PYTHON, [DEBIAN_PYTHON, script, *sys.argv[1:]])
