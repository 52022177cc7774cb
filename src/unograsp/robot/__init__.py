"""The robot experiment (spec §7) in simulation: observe, reason, validate, execute, reset or not.

- :mod:`.interface`: the :class:`Robot` and :class:`Operator` protocols, observations and outcomes;
- :mod:`.sim`: the simulated bin (a scene folder rebuilt on :mod:`unograsp.sim`), :mod:`.fake`: drawn shapes;
- :mod:`.lift` and :mod:`.grasp`: the two executors;
- :mod:`.observe`: observation -> the builder's request, answer -> ids, the current truths;
- :mod:`.physical`: the physics truth (who rests on whom, who moves when an object is lifted alone);
- :mod:`.loop`: paper and closed episodes with resumable step logs; :mod:`.runner`: suites on workers;
- :mod:`.scenarios`, :mod:`.results`, :mod:`.draw`, :mod:`.cli`: suites, tables, pictures, the command.

MuJoCo loads only in :mod:`.sim` and the executors.
"""
