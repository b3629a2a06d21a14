"""Hardware-in-the-loop harness: the flight software as its own process (``cubecorr-fsw``),
a CCSDS Space Packet link to it, fault injection and the HIL mission run (docs/hil.md).

Modules, one concept each: :mod:`~ground.hil.packets` (the packet set, built on
``spacepackets``), :mod:`~ground.hil.link` (lockstep UDP with bounded retries),
:mod:`~ground.hil.faults` (the ``--faults`` spec and the injector), :mod:`~ground.hil.process`
(starting and stopping ``cubecorr-fsw``), :mod:`~ground.hil.proxy` (a ``FlightSoftware`` look-alike
over the link) and :mod:`~ground.hil.runner` (one HIL mission through ``ground.simulation``).
"""
