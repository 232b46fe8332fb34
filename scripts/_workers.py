"""The line protocol of the ``--against REV`` benchmarks: one worker process
per source tree, asked one line at a time (no imports, so that a worker keeps
the flagenv of its own PYTHONPATH)."""


def ask_line(procs: dict, label: str, msg: str) -> str:
    """Send ``msg`` to worker ``procs[label]`` and return its one-line answer;
    a worker that has died raises instead of answering empty."""
    proc = procs[label]
    proc.stdin.write(msg + "\n")
    proc.stdin.flush()
    out = proc.stdout.readline()
    if not out:
        raise RuntimeError(f"the {label} worker died")
    return out
