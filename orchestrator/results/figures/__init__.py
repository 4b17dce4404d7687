"""The figures of a run (``--plot``): trajectories, speeds, errors, distances, the network.

May import: :mod:`orchestrator.results` and what it may import; never the co-simulation.
"""
