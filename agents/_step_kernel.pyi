"""Types of the optional compiled kernel ``agents/_step_kernel.c`` (setup.py).

Arrays are passed as buffers (read: ``y*``, written in place: ``w*``) of the layout the
callers in :mod:`agents.lookahead` and :mod:`agents.value_policy` build; the tuples
hold sizes and field indices (``n``), flags (``p``) and parameters (``d``) in the C
code's order."""

from typing_extensions import Buffer

def step(
    js: Buffer,
    ax: Buffer,
    ay: Buffer,
    head: Buffer,
    mov: Buffer,
    nxt: Buffer,
    rew: Buffer,
    disc: Buffer,
    term: Buffer,
    sizes: tuple[int, ...],
    ego_fields: tuple[int, ...],
    other_fields: tuple[int, ...],
    flags: tuple[bool, bool, bool],
    params: tuple[float, ...],
    /,
) -> None:
    """Next joint states, R_col, discounts and terminal flags; see agents.lookahead."""

def free_runs(
    nxt: Buffer,
    clear: Buffer,
    val: Buffer,
    dist: Buffer,
    sizes: tuple[int, ...],
    fields: tuple[int, ...],
    params: tuple[float, float, float],
    /,
) -> bool:
    """Which straight runs to the goal are clear, their values and the gaps to them."""

def smoothness_cost(
    js: Buffer,
    head: Buffer,
    mov: Buffer,
    speed: Buffer,
    out: Buffer,
    sizes: tuple[int, int, int],
    fields: tuple[int, ...],
    params: tuple[float, ...],
    /,
) -> None:
    """Each candidate's turning and speed-change cost; see agents.value_policy."""

def asked(
    nxt: Buffer,
    term: Buffer,
    clear: Buffer,
    rows: Buffer,
    idx: Buffer,
    sizes: tuple[int, int],
    /,
) -> int:
    """The next states the network must value, as float32 rows; see agents.lookahead."""

def scores(
    rew: Buffer,
    disc: Buffer,
    term: Buffer,
    bound: Buffer,
    idx: Buffer,
    est: Buffer,
    q: Buffer,
    n: int,
    /,
) -> None:
    """Each action's reward plus its discounted next-state value; see agents.lookahead."""

def scan(q: Buffer, stand: int, best: Buffer, sizes: tuple[int, int], /) -> tuple[bool, bool]:
    """Each row's best action, and whether standing may win or bests are tied."""
