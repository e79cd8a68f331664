"""What a run is told: the settings schema, scenario files, the law's settings and profiles
(``gains``), the keys of a taught route, and the shipped catalog. Imports nothing heavier than
numpy at module level.
"""
