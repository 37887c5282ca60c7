"""Make impact_scene.py importable from the DEM tests."""
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
