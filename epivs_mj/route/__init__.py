"""Routes of key images: teach a route on the plant (``teach``), the geometry of its paths
(``paths``). The law that repeats it is ``epivs_mj.laws.route``.
"""
