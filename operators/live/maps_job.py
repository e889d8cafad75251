"""The maps of every groom's refresh, made in step or off the UI thread as one
job (operators/live/background_update.py): online.prepare's Pendings on the main
thread, their maps made (online.make: no bpy) here or on the worker, each
written by online.finish on the main thread. The viewport's follow and the
handlers' refreshes (a lamp dragged, a slider) both make theirs here;
`report(name, refusal)` says how each groom fared (None: its maps written)."""

from collections.abc import Callable

import bpy

from . import background_update, online, session

Report = Callable[[str, BaseException | None], None]


def make(pending: list, report: Report, background: bool) -> None:
    """Make and write the maps of `pending` ((object name, online.Pending) pairs);
    `background`: made on the worker thread and written at the next settle."""
    if not pending:
        return
    if background:
        background_update.start(lambda: _make_all(pending), lambda made: _finish_all(pending, made, report))
    else:
        _finish_all(pending, _make_all(pending), report)


def _make_all(pending) -> list:
    """The worker thread: each groom's maps, or the refusal that stopped them."""
    made = []
    for _, p in pending:
        try:
            made.append(online.make(p))
        except online.REFRESH_FAILURES as exc:
            made.append(exc)
    return made


def _finish_all(pending, made, report: Report) -> None:
    """The main thread: each groom's maps written, unless its object or its
    session state went away meanwhile (those maps are dropped)."""
    if isinstance(made, BaseException):
        raise made  # not a refusal: a fault, shown where it can be seen
    for (name, p), maps in zip(pending, made, strict=True):
        source = bpy.data.objects.get(name)
        if source is None or session.state_of(source) is not p.state:
            continue
        if isinstance(maps, BaseException):
            report(name, maps)
        else:
            online.finish(source, p, maps)
            report(name, None)
