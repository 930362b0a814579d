"""Cylindrical-manipulator controllers, offline engine, metrics, analysis and the ``cyl`` CLI."""
