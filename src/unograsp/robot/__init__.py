"""The robot experiment (spec §7) in simulation: observe, reason, validate, execute, reset or not.

- :mod:`.interface`: the :class:`Robot` and :class:`Operator` protocols, observations and outcomes;
- :mod:`.sim`: the simulated bin (a scene folder rebuilt on :mod:`unograsp.sim`), :mod:`.fake`: drawn shapes;
- :mod:`.robots`: the registry (``sim``, ``replay``, adapters by entry point); :mod:`.replay`: recordings;
- :mod:`.lift` and :mod:`.grasp`: the two executors (:mod:`.rig`: the lift rig they and the probes share);
- :mod:`.observe`: the current truths, answer -> ids; :mod:`.step`: a step's request, made in memory;
- :mod:`.physical`: the physics truth (who rests on whom, who moves when an object is lifted alone);
- :mod:`.operators`: who gives the truths, judges and resets (``sim``, ``human``);
- :mod:`.truths`: the truths a step is validated by (image, physics, extraction);
- :mod:`.options`: a run's options as one typed value (``RunOptions``), each default and check once;
- :mod:`.loop`: paper and closed episodes with resumable step logs; :mod:`.runner`: suites on workers;
- :mod:`.scenarios`, :mod:`.results`, :mod:`.draw`, :mod:`.cli`: suites, tables, pictures, the command.

MuJoCo loads only in :mod:`.sim` and the executors.
"""
