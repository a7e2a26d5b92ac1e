"""``--modulus``, ``--youngs``/``--poisson``, ``--force``, ``--force-topic`` and ``--indenter``: contact mechanics from the command line
(click only; :mod:`curvskel.contact` does the work, imported when asked for).

The options are gathered by their callbacks into one value, ``contact``, passed on with the
analysis options: a callable that completes an analysis (``analyze``) or a
:class:`~curvskel.contact.ContactModel` (``sequence``).
"""

from __future__ import annotations

import math

import click

__all__ = ["_contact_options"]

_NAMES = ("modulus", "youngs", "poisson", "force", "force_topic", "indenter")


class _Completer:
    """``analyze``'s contact: the analysis completed by :func:`curvskel.contact.with_contact`."""

    def __init__(self, modulus, force, indenter=None):
        self.modulus, self.force, self.indenter = modulus, force, indenter

    def __call__(self, result):
        from .contact import with_contact

        return with_contact(result, modulus=self.modulus, force=self.force, indenter=self.indenter)

    def __repr__(self) -> str:
        return (
            f"contact(modulus={self.modulus!r}, force={self.force!r}, "
            f"indenter={None if self.indenter is None else str(self.indenter)!r})"
        )


def _build(ctx, raw: dict):
    """The ``contact`` value from the six options (None without any)."""
    from .contact import ContactModel, parse_indenter, plane_strain_modulus, read_forces

    try:
        indenter = parse_indenter(raw["indenter"])
    except ValueError as exc:
        raise click.UsageError(str(exc).replace("`indenter`", "--indenter"), ctx) from None
    try:
        modulus = plane_strain_modulus(raw["modulus"], raw["youngs"], raw["poisson"])
    except ValueError as exc:
        raise click.UsageError(
            str(exc)
            .replace("`modulus`", "--modulus")
            .replace("`youngs`", "--youngs")
            .replace("`poisson`", "--poisson"),
            ctx,
        ) from None
    force = raw["force"]
    if raw["force_topic"] is not None:
        if ctx.command.name != "sequence":
            raise click.UsageError(
                "--force-topic reads the forces of a sequence's bag: it goes with "
                "'curvskel sequence BAG'",
                ctx,
            )
        if force is not None:
            raise click.UsageError("give --force FILE or --force-topic TOPIC, not both", ctx)
        if modulus is not None:
            raise click.UsageError(
                "give --modulus (or --youngs and --poisson), which gives the force, or "
                "--force-topic, which gives the modulus, not both",
                ctx,
            )
        if ctx.params.get("source") is None:  # click has not read SOURCE yet: name the fix
            raise click.UsageError("--force-topic reads the bag SOURCE; give SOURCE first", ctx)
        return ContactModel(
            forces=read_forces(ctx.params["source"], topic=raw["force_topic"]), indenter=indenter
        )
    if modulus is None and force is None and indenter is None:
        return None
    if modulus is not None and force is not None:
        raise click.UsageError(
            "give --modulus (or --youngs and --poisson), which gives the force, or --force, "
            "which gives the modulus, not both",
            ctx,
        )
    if ctx.command.name == "analyze":
        if force is not None:
            try:
                force = float(force)
            except ValueError:
                raise click.UsageError(
                    f"--force for one cloud is the force in newtons (a number); got {force!r} "
                    "(a force file goes with 'curvskel sequence')",
                    ctx,
                ) from None
            if not math.isfinite(force) or force < 0:
                raise click.UsageError(
                    f"--force must be a finite number of newtons >= 0; got {force!r}", ctx
                )
        return _Completer(modulus, force, indenter)
    return ContactModel(
        modulus=modulus, forces=None if force is None else read_forces(force), indenter=indenter
    )


def _gather(ctx, param, value):
    raw = ctx.meta.setdefault("curvskel_contact", {})
    raw[param.name] = value
    if len(raw) == len(_NAMES):  # the last of them: every value is known
        ctx.params["contact"] = _build(ctx, raw)
    return value


def _contact_options(f):
    """The contact options of ``analyze`` (--force NEWTONS) and ``sequence`` (--force FILE)."""
    opts = [
        click.option(
            "--modulus",
            type=float,
            default=None,
            expose_value=False,
            callback=_gather,
            help="Contact mechanics: the plane-strain modulus E* = E/(1-nu^2) of the pressed object, "
            "in Pa; each deformation's contact then gets its force and pressure.",
        ),
        click.option(
            "--youngs",
            type=float,
            default=None,
            expose_value=False,
            callback=_gather,
            help="Contact mechanics: Young's modulus E (Pa), with --poisson, instead of --modulus.",
        ),
        click.option(
            "--poisson",
            type=float,
            default=None,
            expose_value=False,
            callback=_gather,
            help="Poisson's ratio nu in (-1, 0.5], with --youngs.",
        ),
        click.option(
            "--force",
            default=None,
            expose_value=False,
            callback=_gather,
            help="Contact mechanics: the force pressing the surface, which gives its modulus E*: "
            "newtons (analyze), or a CSV of frame,force or stamp,force in newtons (sequence, "
            "which then fits the force-indentation curve and E* with its confidence interval).",
        ),
        click.option(
            "--force-topic",
            default=None,
            expose_value=False,
            callback=_gather,
            help="Contact mechanics, a sequence from a bag: its geometry_msgs/WrenchStamped topic of "
            "the force (the magnitude, by header stamp), instead of --force FILE.",
        ),
        click.option(
            "--indenter",
            default=None,
            expose_value=False,
            callback=_gather,
            help="Contact mechanics: the indenter's shape when it is known, instead of inferring it "
            "from each dent: sphere, sphere:RADIUS, flat_punch, flat_punch:RADIUS, edge, cylinder "
            "(lying on the surface) or other; RADIUS in metres, or with a unit (sphere:20mm). Only "
            "that model is fitted.",
        ),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f
