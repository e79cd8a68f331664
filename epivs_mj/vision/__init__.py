"""The image pipeline: corners of the coded squares (``detection``, ``identification``) and their
Lucas-Kanade tracker (``tracker``), fundamental matrices and epipoles (``fundamental``), the
planar-motion estimator (``planar``), and the image measures a law may ask for (``measures``).
"""
