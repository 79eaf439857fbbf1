"""The seisocc binary this package drives: ``$SEISOCC_BIN``, else ``seisocc`` on the PATH.

Every call is a process: a task killed with its worker leaves no state behind in Python, and a
task run from Dask is the same command an array job runs.
"""
import json
import os
import shutil
import subprocess


class SeisoccError(RuntimeError):
    """A seisocc command failed: its exit code (2: bad input) and its message."""

    def __init__(self, args, code, message):
        super().__init__(f"seisocc {' '.join(args)} exited {code}: {message.strip()}")
        self.code = code
        self.message = message


def binary():
    path = os.environ.get("SEISOCC_BIN") or shutil.which("seisocc")
    if not path:
        raise FileNotFoundError("the seisocc binary: set SEISOCC_BIN or put seisocc on the PATH")
    return path


def call(*args, env=None):
    """Runs ``seisocc ARGS --json`` and returns its JSON output (a dict)."""
    argv = [binary(), *map(str, args), "--json"]
    done = subprocess.run(argv, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise SeisoccError([str(a) for a in args], done.returncode, done.stderr)
    return json.loads(done.stdout)
