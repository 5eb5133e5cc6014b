"""
Anti-dive line and pitch estimation for farm tractors with a suspended front axle.

Implements Gobbi, Mastinu, Previati, "Farm tractors with suspended front axle: Anti-dive and
anti-lift characteristics", J. Terramechanics 56 (2014) 157-172. Layers, each importing only
the ones before it: ``core`` (pure physics and estimation), ``bag`` (the topic contract and
rosbag2 I/O), ``sim`` (truth model), ``nodes`` and ``cli``.
"""

__version__ = '0.1.0'
