"""What a slave offers the FMU's loader shim so that hot FMI calls skip pythonfmu's wrapper.

pythonfmu's binary turns every FMI call into a Python method call built
from scratch: a list of value references, a list of values back, then a
pass over the log queue - about a microsecond per call before a value
moves.  The shim (``src/fmu_shim/auvsync_shim.c``) sits in front of that
binary.  A slave whose variables come from
:func:`auvsync_fmu_support.declare.register` offers it, when it is constructed:

* ``_fast_kinds``: one byte per value reference - ``INPUT`` for a Real
  input, ``LIGHT`` / ``OUTPUT`` for a Real output (see ``light_outputs``
  in :func:`~auvsync_fmu_support.declare.register`), 0 for everything else;
* ``_fast_names``: the attribute name of each value reference (None for 0);
* FMI 3 (:mod:`auvsync_fmu_support.fmi3`): the two tables have one entry per
  *element* (an array's elements in order), and ``_fast_first`` gives the
  first entry of each value reference (and one past the last);
* ``_fast_calls``: ``_refresh``, ``_refresh_light`` and ``do_step(t, h)``,
  each wrapped to answer ``DONE`` or ``TAKE_SLOW_PATH`` instead of raising.

With them the shim serves, holding the GIL but calling no Python function:

* ``fmi2SetReal`` of inputs: each value put in the instance ``__dict__``, then
  ``_dirty = True`` - what the slave's own setters do;
* ``fmi2GetReal`` of inputs and outputs: ``_refresh()`` (or
  ``_refresh_light()`` when only light outputs are read) first if the slave
  is ``_dirty`` and an output is read - what its lazy getters do - then
  each value read from the instance ``__dict__`` (where
  :class:`~auvsync_fmu_support.fast_access.FastAccess` keeps the variables too);
* ``fmi2DoStep``: ``_fast_step(t, h)``.

So the slave's attributes stay the one truth; nothing is mirrored.
Whatever is not in the tables (parameters, Integer and String variables,
any call during initialisation mode...), and every call after which the
slave has a log message waiting or raised, goes through pythonfmu: a
refresh that raised, or a step that raised or returned False, is kept and
handed to pythonfmu's ``get_real`` or ``do_step`` call, which raises or
returns it (so no step is taken twice, and the watchdog's FmuTimeout is
not lost).  ``AUVSYNC_FMU_FAST=0`` in the environment turns the
shim's side off (every call then takes pythonfmu's path).

The handshake: the constructor puts the slave in ``sys._auvsync_fast_offer``;
the shim takes it (and deletes it) right after pythonfmu's
``fmi2Instantiate`` returns, and uses it only when its instance name and
constructing thread match.  A slave built in-process, or an FMU loaded
without the shim, leaves the offer unused.

Standard library only: bundled into every FMU.
"""

from __future__ import annotations

import os
import sys
import threading

#: kinds of value references in ``_fast_kinds``
SLOW, INPUT, LIGHT, OUTPUT = 0, 1, 3, 4
#: what ``_fast_step`` answers the shim
DONE, DRAIN, TAKE_SLOW_PATH = 0, 1, 2


def enabled_by_environment() -> bool:
    return os.environ.get("AUVSYNC_FMU_FAST", "1").lower() not in ("0", "no", "off", "false")


def offer(slave, access) -> None:
    """Give ``slave`` the tables and the step the shim uses, and offer it to the shim.

    ``access`` is the slave's :class:`auvsync_fmu_support.fast_access.FastAccess` (kinds,
    roles and names of its value references).  Only lazy slaves (``_dirty``)
    are offered.
    """
    n_vr = max(access.kind) + 1 if access.kind else 0
    fmi3 = getattr(slave, "fmi_version", 2) == 3
    kinds, names, first = bytearray(), [], []
    for vr in range(n_vr):
        # FMI 2: one slot per value reference; FMI 3: one per element (an array's, in order), the first of each
        # value reference in _fast_first
        first.append(len(kinds))
        kind, role = access.kind.get(vr), access.role.get(vr)
        served = kind == "Real" and role in ("input", "output", "light")
        for name in access.names[vr] if (fmi3 and vr in access.names) else (access.name.get(vr),):
            kinds.append((INPUT if role == "input" else LIGHT if role == "light" else OUTPUT) if served else SLOW)
            names.append(sys.intern(name) if served else None)
    slave._fast_kinds = bytes(kinds)
    slave._fast_names = tuple(names)
    if fmi3:
        slave._fast_first = tuple(first + [len(kinds)])
    slave._fast_owner = threading.get_ident()
    queue = slave.log_queue
    do_step = slave.do_step
    pending = []  # what a step handed to pythonfmu left: (exception or None, result)

    def fast_step(current_time, step_size):
        if queue:
            return TAKE_SLOW_PATH  # pythonfmu delivers the waiting messages first
        try:
            result = do_step(current_time, step_size)
        except BaseException as err:  # pythonfmu raises it again, and reports it
            pending.append((err, None))
            return TAKE_SLOW_PATH
        if not result:
            pending.append((None, result))
            return TAKE_SLOW_PATH
        return DRAIN if queue else DONE

    def slow_step(current_time, step_size):
        if pending:
            err, result = pending.pop()
            if err is not None:
                raise err
            return result
        return do_step(current_time, step_size)

    def reporting(refresh):
        def fast_refresh():
            try:
                refresh()
            except BaseException as err:  # pythonfmu's get raises it, and reports it
                pending.append((err, None))
                return TAKE_SLOW_PATH
            return DONE

        return fast_refresh

    get_name = "get_float64" if fmi3 else "get_real"
    get_real = getattr(slave, get_name)

    def slow_get_real(vrs):
        if pending:
            raise pending.pop()[0]
        return get_real(vrs)

    # without light outputs there are no LIGHT kinds, and the second entry is never called
    slave._fast_calls = (reporting(slave._refresh), reporting(getattr(slave, "_refresh_light", slave._refresh)), fast_step)
    slave.do_step = slow_step  # what pythonfmu calls
    setattr(slave, get_name, slow_get_real)
    sys._auvsync_fast_offer = slave
