"""unograsp: obstruction reasoning for robotic grasping.

The core (scene model, obstruction graphs, target queries, traces and
evaluation) needs only numpy, scipy, pillow and OpenCV; simulation, models
and training live behind extras and are imported lazily.
"""

__version__ = "0.1.0"
