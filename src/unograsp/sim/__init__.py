"""The MuJoCo world shared by the scene generator and the robot loop.

Modules, in the order the data flows:

- :mod:`.gl` picks a headless OpenGL backend and imports MuJoCo;
- :mod:`.assets` is the object catalogue (primitives, household, pybullet),
  :mod:`.household` prepares the textured household models once (cache),
  :mod:`.randobj` re-exports pybullet's random meshes, :mod:`.colours` names colours;
- :mod:`.layout` is the bin and the cameras (no MuJoCo needed);
- :mod:`.builder` turns a bin, cameras and a list of objects into a compiled model;
- :mod:`.physics` drops the objects in waves and lets them settle;
- :mod:`.render` renders RGB, depth, the instance map and amodal masks;
- :mod:`.world` rebuilds a stored scene folder's bin (assets and poses) as a live world.

Beside them, with numpy and OpenCV only (no MuJoCo, so a built benchmark can
be degraded offline): :mod:`.sensor` (depth sensor models), :mod:`.segmenter`
(instance segmenter models) and :mod:`.perception` (a choice of both, its
seeds, and how it degrades a view).

Nothing here is imported by ``import unograsp``; MuJoCo loads only when a
world is built.
"""
