"""Synthetic cluttered-bin scenes rendered with MuJoCo.

Modules, in the order the data flows:

- :mod:`.gl` picks a headless OpenGL backend and imports MuJoCo;
- :mod:`.assets` is the object catalogue (primitives, household, pybullet);
- :mod:`.household` prepares the textured household models once (cache);
- :mod:`.builder` turns a bin and a list of objects into an ``MjSpec``;
- :mod:`.physics` drops the objects in waves and lets them settle;
- :mod:`.render` renders RGB, depth, the instance map and amodal masks;
- :mod:`.generate` makes one :class:`unograsp.scene.Scene` from a seed;
- :mod:`.executor` runs many scenes on local processes or Ray;
- :mod:`.cli` and :mod:`.visualize` are the ``generate`` and ``visualize`` commands.

Nothing here is imported by ``import unograsp``; MuJoCo loads only when a
scene is generated.
"""
