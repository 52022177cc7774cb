"""Synthetic cluttered-bin scenes rendered with MuJoCo (on the shared world of :mod:`unograsp.sim`).

Modules, in the order the data flows:

- :mod:`.plan` decides a scene's objects, sizes, colours and cameras from its seed;
- :mod:`.generate` makes one :class:`unograsp.scene.Scene` from a seed (build,
  settle and render with :mod:`unograsp.sim`);
- :mod:`.executor` runs many scenes on local processes or Ray;
- :mod:`.cli` and :mod:`.visualize` are the ``generate`` and ``visualize`` commands.

Nothing here is imported by ``import unograsp``; MuJoCo loads only when a
scene is generated.
"""
