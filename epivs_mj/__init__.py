"""epivs-mj: epipolar visual servoing from three views (Becerra et al., T-RO 2011) in MuJoCo."""

__version__ = "0.1.0"
