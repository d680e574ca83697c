"""Types of the optional compiled kernel ``agents/_norm_kernel.c`` (setup.py).

Arrays are passed as buffers (read: ``y*``, written in place: ``w*``) of the layout the
callers in :mod:`agents.lookahead` build; the tuples hold sizes and field indices
(``n``) and parameters (``d``) in the C code's order."""

from typing_extensions import Buffer

def counts(
    js: Buffer,
    head: Buffer,
    ux: Buffer,
    uy: Buffer,
    t: Buffer,
    dt: Buffer,
    out: Buffer,
    sizes: tuple[int, ...],
    fields: tuple[int, ...],
    side: float,
    per_agent: bool,
    filter_slots: bool,
    horizon: float,
    norm: tuple[float, ...],
    /,
) -> int:
    """R_norm's sample counts per (state, action); see agents.lookahead."""

def penalties(
    js: Buffer,
    ax: Buffer,
    ay: Buffer,
    head: Buffer,
    mov: Buffer,
    t: Buffer,
    out: Buffer,
    sizes: tuple[int, ...],
    fields: tuple[int, ...],
    side: float,
    per_agent: bool,
    filter_slots: bool,
    params: tuple[float, ...],
    charge: float,
    norm: tuple[float, ...],
    /,
) -> int:
    """R_norm of every candidate action of every joint state; see agents.lookahead."""

def free_runs_meet_sets(
    nxt: Buffer,
    dist: Buffer,
    clear: Buffer,
    sizes: tuple[int, ...],
    fields: tuple[int, ...],
    side: float,
    rest: float,
    norm: tuple[float, ...],
    /,
) -> int:
    """Strike off the free runs that may meet a neighbour in a penalty set."""
