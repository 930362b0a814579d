"""
Controllers for the cylindrical manipulator, the offline
engine, metrics, analysis and the ``cyl`` CLI.
"""
