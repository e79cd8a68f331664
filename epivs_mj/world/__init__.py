"""The simulated world: the MuJoCo model and its named accessors (``physics``), the plants
(kinematic unicycle, MuJoCo robot), the scene's square patterns, the off-screen renderer and the
render worker process.
"""
