"""teachtool: teach, author, replay and learn grasps with a passive sensorised hand.

The core (session, keypoints, template, replay, experiment, record) imports neither Textual,
torch nor MuJoCo; those live in ``tui/``, ``predict/`` and ``rig/`` respectively.
"""

__version__ = "0.1.0"
