"""The compiled core's interface: how components declare their slots and how ehss compiles and
caches the laws that read them.

============  ==================================================================================
``slots``     named slots: a component's parameters, states and signals declared once, the flat
              vectors' offsets derived from the declarations (:mod:`ehss.core.slots`)
``layout``    the simulator's own slots and the kernel's private vectors, and the constants the
              laws read every block at (:mod:`ehss.core.layout`)
``jit``       the decorators every compiled law uses (:mod:`ehss.core.jit`)
``cache``     where compiled code is cached on disk, what is there, how to clear it
``config``    validated conversion between configuration mappings and the API's dataclasses
``validate``  the parameter checks (finite, positive, a choice, ...)
============  ==================================================================================

This package imports nothing at import time: ``layout`` stands on the plant's declarations
(:mod:`ehss.plant`), which stand on ``slots``.
"""
