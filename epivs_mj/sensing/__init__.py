"""Sensing: the world in, measured epipoles out (``reading.Reading``), behind one interface
(``reading.Sensing``): ``exact`` (eqs. 3-5), ``points`` (the paper's simulation), ``rendered``
(MuJoCo images through the vision); ``factory.make_sensing`` picks the scenario's.
"""
