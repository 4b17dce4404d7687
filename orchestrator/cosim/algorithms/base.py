"""The interface of a master algorithm: who steps when, and how the values move between the FMUs.

To add an algorithm (say a multi-rate or an error-controlled one), write one
module in this package with a subclass of :class:`Algorithm` and add one
line to ``ALGORITHMS`` in ``__init__.py``; nothing else changes.  The name
is what ``master = "..."`` of a scenario and ``--master`` of the CLI give
(their own lists of choices, in :mod:`auvsync_orchestrator.scenario` and the
campaign spec, must then learn it too).

What the master (:class:`~auvsync_orchestrator.cosim.master.CoSimulation`) does
for every algorithm, before and after it:

* instantiation and initialisation (:mod:`..execution`): parameters,
  initialisation mode, fixed inputs and signals at t_0, the connections in
  dependency order, initialisation mode left, the connections in dependency
  order again (``resolve``, below);
* the first row, recorded at t_0 and checked;
* after the algorithm: fmi2Terminate, fmi2FreeInstance, the Results; on a
  failure, the error with its time and the partial results.

What an algorithm decides:

* :meth:`Algorithm.exchange`: the prepared FMI calls (:class:`~..calls.Ready`)
  that move the values between the FMUs at each communication point, after
  the steps, in the order they are made.  Build them from the execution's
  transfers (:meth:`~..execution.Execution.staged_transfers`,
  :meth:`~..execution.Execution.pairwise_transfers`) ordered with
  :func:`~..transfers.in_order` or :func:`~..transfers.all_at_once`.
* :meth:`Algorithm.take_steps`: the loop over the communication points.
  The default, :func:`~..stepping.fixed_steps`, steps every FMU by the one
  communication step h, sets the signals, makes the exchange calls and
  records the row, from C in blocks of steps or from Python.  A multi-rate
  algorithm (FMU i stepping every m_i communication points with m_i h) or
  an error-controlled one (sub-steps with rollback between communication
  points) overrides it: it receives the :class:`~..stepping.Steps` of the
  run and must, for each communication point k it completes, leave the
  inputs of t_k set, hand the recorded row to ``steps.recording`` (its sink
  and divergence check) where ``record_at[k]``, keep ``steps.live["rows"]``
  at k + 1 and ``steps.phase_t`` at the time of the calls in flight, stop
  at the end of a step once ``steps.stop.signum`` is set, mark each FMU call
  in ``steps.slot`` for the watchdog, and set ``steps.spent`` and
  ``steps.loop_time`` at the end.  The results rows stay at t_0 + k h.
"""

from __future__ import annotations

from typing import ClassVar

from ..stepping import Steps, fixed_steps


class Algorithm:
    """A master algorithm: :attr:`name`, :meth:`exchange` and, unless fixed-step, :meth:`take_steps`."""

    #: its name in ``ALGORITHMS`` (``master = "..."`` in a scenario, ``--master``)
    name: ClassVar[str] = ""

    def exchange(self, execution, loaded, resolve) -> list:
        """The calls that move the values at each communication point after the steps, in the order they are made.

        ``execution``: the :class:`~..execution.Execution`; ``loaded``: its
        instances, initialised; ``resolve``: the calls that resolved the
        inputs in dependency order at t_0 (each read after the writes it
        depends on: an algorithm without step delay may reuse them).
        """
        raise NotImplementedError

    def take_steps(self, steps: Steps) -> None:
        """Take the run's communication steps (see the module docstring); fixed-step by default."""
        fixed_steps(steps)
