"""``curvskel warmup``: compile the fast kernels once, before the first analysis (:mod:`curvskel._warmup`)."""

from __future__ import annotations

import click

from ._cli_options import _quiet_option

__all__ = ["warmup_command"]


@click.command("warmup")
@_quiet_option("No progress line or summary.")
def warmup_command(quiet):
    """Compile the fast kernels once for this installation (numba's cache keeps them).

    The first analysis after an installation otherwise compiles them itself
    (tens of seconds, benchmarks/speed/bench_compile.md); run this after `pip install`, in
    a container's build or on a new machine's workers. With the kernels already
    compiled it loads them and returns in a second or two.
    """
    from ._terminal import Progress
    from ._warmup import warmup

    with Progress(unit="steps") as progress:

        def on_step(i, n, label):
            progress.total = n
            progress.set(f"compiling: {label}", done=i)

        record = warmup(on_step=on_step)
    if not quiet:
        if record["kernels"]:
            click.echo(
                f"curvskel: compiled {record['kernels']} kernel signatures in {record['compile_s']:.1f} s; "
                f"later runs load them from numba's cache ({record['seconds']:.1f} s in all)",
                err=True,
            )
        else:
            click.echo(
                f"curvskel: the kernels were compiled already: loaded from numba's cache "
                f"({record['seconds']:.1f} s)",
                err=True,
            )
